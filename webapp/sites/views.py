"""Site administration for engineers: the members of a site, invite, change role, remove.

Staff manage everything in the Django admin (/admin/); an engineer manages the people of the
sites where they are an engineer. A site keeps at least one engineer.

An invitation is accepted by the person invited: nobody joins a site without consent. The
members page answers an invitation the same way whatever the name (an account of that name
or not): a link to give the person, where an existing user accepts (after logging in) and a
new one chooses a password; an existing user also finds it on their Sites page.
"""

from __future__ import annotations

import secrets
from datetime import timedelta

from django import forms
from django.contrib import messages
from django.contrib.auth import get_user_model, login
from django.contrib.auth.decorators import login_required
from django.contrib.auth.forms import SetPasswordForm
from django.contrib.auth.views import redirect_to_login
from django.core.exceptions import PermissionDenied
from django.db import IntegrityError, transaction
from django.shortcuts import get_object_or_404, redirect, render
from django.urls import reverse
from django.utils import timezone

from webapp.sites import access
from webapp.sites.models import Invitation, Membership, Role, Site


class InviteForm(forms.Form):
    username = forms.CharField(max_length=150, label="user name")
    role = forms.ChoiceField(choices=Role.choices, initial=Role.VIEWER)


class SettingsForm(forms.ModelForm):
    """What a site's engineers set for its measured data: its time zone and the unit of a
    trend's temperature whose column names none."""

    class Meta:
        model = Site
        fields = ["timezone", "temperature_unit"]
        labels = {"timezone": "time zone", "temperature_unit": "default temperature unit"}
        help_texts = {
            "timezone": "IANA name, e.g. Europe/Berlin: pages show times in it, local time "
            "stamps of a trend are read in it.",
            "temperature_unit": "A trend's temperature (a point mapped to a temperature, or a "
            "setpoint beside one) whose column has no unit is read in it; the upload "
            "proposes it, each trend keeps the one it was uploaded with.",
        }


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
    invitations = _valid().filter(username=request.user.username).select_related("site")
    return render(request, "sites/list.html", {"rows": rows, "invitations": invitations})


@login_required
def site_members(request, pk: int):
    site = _managed_site(request, pk)
    action = request.POST.get("action") if request.method == "POST" else None
    form = InviteForm(request.POST if action == "invite" else None)
    settings_form = SettingsForm(request.POST if action == "settings" else None, instance=site)
    if request.method == "POST":
        if action == "invite" and form.is_valid():
            _invite(request, site, form.cleaned_data)
            return redirect("site-members", pk=site.pk)
        if action == "settings" and settings_form.is_valid():
            settings_form.save()
            messages.success(request, f"The settings of {site.name} were saved.")
            return redirect("site-members", pk=site.pk)
        if action in ("role", "remove"):
            member = get_object_or_404(Membership, site=site, pk=request.POST.get("membership"))
            _change(request, site, member, action, request.POST.get("role"))
            return redirect("site-members", pk=site.pk)
    members = Membership.objects.filter(site=site).select_related("user").order_by("user__username")
    return render(
        request,
        "sites/members.html",
        {
            "site": site,
            "members": members,
            "form": form,
            "settings_form": settings_form,
            "roles": Role.choices,
            "invitations": _valid().filter(site=site).order_by("username"),
        },
    )


def _valid():
    """The invitations not expired yet."""
    since = timezone.now() - timedelta(days=Invitation.VALID_DAYS)
    return Invitation.objects.filter(created_at__gte=since)


def _invite(request, site: Site, data: dict) -> None:
    """One reply whatever the name: whether an account of that name exists stays unsaid."""
    username = data["username"].strip()
    Invitation.objects.filter(site=site, username=username).delete()  # a new link
    invitation = Invitation.objects.create(
        site=site,
        username=username,
        role=data["role"],
        token=secrets.token_urlsafe(32),
        invited_by=request.user,
    )
    link = request.build_absolute_uri(reverse("site-invitation", args=[invitation.token]))
    messages.success(
        request,
        f"{username} is invited to {site.name} as {data['role']}. Give them this link, valid "
        f"for {Invitation.VALID_DAYS} days: {link} (with an account of that name, they also "
        "find the invitation on their Sites page).",
    )


def invitation(request, token: str):
    """The invited person's page: accept or decline (logged in as the invited name), log in
    first (an account of that name exists), or choose a password (a new account)."""
    inv = get_object_or_404(_valid().select_related("site"), token=token)
    User = get_user_model()
    if not request.user.is_authenticated:
        if User.objects.filter(username=inv.username).exists():
            return redirect_to_login(request.get_full_path())
        return _new_account(request, inv)
    if request.user.username != inv.username:
        messages.error(request, "This invitation is for another account.")
        return redirect("sites")
    if request.method == "POST":
        return _answer(request, inv, accept=request.POST.get("action") == "accept")
    return render(request, "sites/invitation.html", {"inv": inv})


def _answer(request, inv: Invitation, *, accept: bool):
    with transaction.atomic():
        if accept:
            _, made = Membership.objects.get_or_create(
                site=inv.site, user=request.user, defaults={"role": inv.role}
            )
            if made:
                messages.success(request, f"You joined {inv.site.name} as {inv.role}.")
        else:
            messages.success(request, f"You declined the invitation to {inv.site.name}.")
        inv.delete()
    return redirect("sites")


def _new_account(request, inv: Invitation):
    User = get_user_model()
    user = User(username=inv.username)
    form = SetPasswordForm(user, request.POST or None)
    if request.method == "POST" and form.is_valid():
        try:
            with transaction.atomic():
                form.save()
                Membership.objects.create(site=inv.site, user=user, role=inv.role)
                inv.delete()
        except IntegrityError:  # the name was taken meanwhile: log in and accept
            return redirect_to_login(request.get_full_path())
        login(request, user, backend="django.contrib.auth.backends.ModelBackend")
        messages.success(request, f"Welcome: you joined {inv.site.name} as {inv.role}.")
        return redirect("sites")
    return render(request, "sites/invitation.html", {"inv": inv, "form": form})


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
