"""A first password that someone else set (the first user's, generated and shown once) is
changed at the first login: until then every page leads to the change of password.

``FirstPassword`` marks such a user; :func:`first_password` is the middleware that sends them
to :class:`ChangePassword`, which clears the mark. The API (token authentication) is left as it
is: its tokens are made for scripts, not for a person's first login.
"""

from __future__ import annotations

from django.contrib import messages
from django.contrib.auth import views as auth_views
from django.shortcuts import redirect
from django.urls import reverse, reverse_lazy

from webapp.sites.models import FirstPassword


class ChangePassword(auth_views.PasswordChangeView):
    template_name = "registration/password_change_form.html"
    success_url = reverse_lazy("dashboard")

    def form_valid(self, form):
        response = super().form_valid(form)
        FirstPassword.objects.filter(user=self.request.user).delete()
        messages.success(self.request, "Your password was changed.")
        return response


def first_password(get_response):
    """Middleware: a user who still has their first password sees only the change of it."""

    def middleware(request):
        user = getattr(request, "user", None)
        if (
            user is not None
            and user.is_authenticated
            and not request.path.startswith(("/api/", "/static/"))
            and request.path not in (reverse("password-change"), reverse("logout"))
            and FirstPassword.objects.filter(user=user).exists()
        ):
            messages.info(request, "Choose your own password first: the first one was shown.")
            return redirect("password-change")
        return get_response(request)

    return middleware
