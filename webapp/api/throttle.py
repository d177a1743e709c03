"""Login attempts are throttled: DRF's scoped rate ("login", LOOPCHECK_LOGIN_RATE in the
settings) per client address, for the token endpoint and the login page together, so that a
password cannot be guessed faster by using both."""

from __future__ import annotations

import math

from django.contrib.auth import views as auth_views
from rest_framework.authtoken.views import ObtainAuthToken
from rest_framework.settings import api_settings
from rest_framework.throttling import ScopedRateThrottle

SCOPE = "login"


class LoginThrottle(ScopedRateThrottle):
    """ScopedRateThrottle that reads the rates from the settings each time (DRF binds them
    when the class is made), so that a changed setting applies."""

    @property
    def THROTTLE_RATES(self):  # noqa: N802 - DRF's name
        return api_settings.DEFAULT_THROTTLE_RATES

    def get_cache_key(self, request, view):
        # Per client address, signed in or not: the attempt is to sign in.
        return self.cache_format % {"scope": self.scope, "ident": self.get_ident(request)}


class TokenView(ObtainAuthToken):
    """POST username and password -> {"token": ...}; 429 with Retry-After past the rate."""

    throttle_classes = [LoginThrottle]
    throttle_scope = SCOPE


class LoginView(auth_views.LoginView):
    """Django's login page; a POST past the rate answers 429 with Retry-After and the form."""

    throttle_scope = SCOPE

    def post(self, request, *args, **kwargs):
        throttle = LoginThrottle()
        if throttle.allow_request(request, self):
            return super().post(request, *args, **kwargs)
        wait = math.ceil(throttle.wait() or 1)
        # An unbound form: a bound one would check the password while it cleans.
        form = self.get_form_class()(request, initial={"username": request.POST.get("username")})
        message = f"Too many attempts to log in; try again in {wait} s."
        context = self.get_context_data(form=form, throttled=message)
        response = self.render_to_response(context, status=429)
        response["Retry-After"] = str(wait)
        return response
