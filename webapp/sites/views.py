"""Site administration for engineers: the members of a site, invite, change role, remove.

Staff manage everything in the Django admin (/admin/); an engineer manages the people of the
sites where they are an engineer. A site keeps at least one engineer.
"""

from __future__ import annotations

import secrets

from django import forms
from django.contrib import messages
from django.contrib.auth import get_user_model
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied
from django.db import transaction
from django.shortcuts import get_object_or_404, redirect, render

from webapp.sites import access
from webapp.sites.models import Membership, Role, Site


class InviteForm(forms.Form):
    username = forms.CharField(max_length=150, label="user name")
    email = forms.EmailField(required=False, label="e-mail (for a new account)")
    role = forms.ChoiceField(choices=Role.choices, initial=Role.VIEWER)


def _managed_site(request, pk: int) -> Site:
    """The site if the user is an engineer there (404 for other sites, 403 for viewers)."""
    site = get_object_or_404(access.sites_of(request.user), pk=pk)
    if not access.can_edit(request.user, site):
        raise PermissionDenied("only engineers of this site manage its members")
    return site


@login_required
def site_list(request):
    sites = list(access.sites_of(request.user))
    roles = dict(Membership.objects.filter(user=request.user).values_list("site_id", "role"))
    rows = [(s, roles.get(s.pk)) for s in sites]
    return render(request, "sites/list.html", {"rows": rows})


@login_required
def site_members(request, pk: int):
    site = _managed_site(request, pk)
    form = InviteForm(request.POST if request.POST.get("action") == "invite" else None)
    if request.method == "POST":
        action = request.POST.get("action")
        if action == "invite" and form.is_valid():
            _invite(request, site, form.cleaned_data)
            return redirect("site-members", pk=site.pk)
        if action in ("role", "remove"):
            member = get_object_or_404(Membership, site=site, pk=request.POST.get("membership"))
            _change(request, site, member, action, request.POST.get("role"))
            return redirect("site-members", pk=site.pk)
    members = Membership.objects.filter(site=site).select_related("user").order_by("user__username")
    return render(
        request,
        "sites/members.html",
        {"site": site, "members": members, "form": form, "roles": Role.choices},
    )


def _invite(request, site: Site, data: dict) -> None:
    User = get_user_model()
    user = User.objects.filter(username=data["username"]).first()
    if user is None:
        password = secrets.token_urlsafe(12)
        user = User.objects.create_user(data["username"], email=data["email"], password=password)
        messages.success(
            request,
            f"Account {user.username} created. Give them this first password, which is shown "
            f"once: {password}",
        )
    if Membership.objects.filter(site=site, user=user).exists():
        messages.error(request, f"{user.username} is a member of {site.name} already.")
        return
    Membership.objects.create(site=site, user=user, role=data["role"])
    messages.success(request, f"{user.username} joined {site.name} as {data['role']}.")


def _change(request, site: Site, member: Membership, action: str, role: str | None) -> None:
    with transaction.atomic():
        engineers = Membership.objects.select_for_update().filter(site=site, role=Role.ENGINEER)
        last = member.role == Role.ENGINEER and engineers.count() == 1
        if action == "remove":
            if last:
                messages.error(request, "A site keeps at least one engineer: add another first.")
                return
            member.delete()
            messages.success(request, f"{member.user.username} no longer belongs to {site.name}.")
            return
        if role not in Role.values:
            messages.error(request, "Choose engineer or viewer.")
            return
        if last and role != Role.ENGINEER:
            messages.error(request, "A site keeps at least one engineer: add another first.")
            return
        member.role = role
        member.save(update_fields=["role"])
        messages.success(request, f"{member.user.username} is now {role} at {site.name}.")
