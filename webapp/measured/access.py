"""The measured data's objects as the site's permission model gives them: 404 for the objects of
another site, 403 for a viewer who would change something (``webapp.sites.access``)."""

from __future__ import annotations

from django.core.exceptions import PermissionDenied
from django.http import Http404
from django.shortcuts import get_object_or_404

from webapp.measured.models import Calibration, Trend
from webapp.sites import access
from webapp.sites.models import Role


def trend_for(user, pk: int, *, edit: bool = False) -> Trend:
    qs = access.visible(Trend.objects.select_related("site", "system_model"), user)
    trend = get_object_or_404(qs, pk=pk)
    if edit and not access.can_edit(user, trend.site_id):
        raise PermissionDenied("viewers can read but not change measured data")
    return trend


def calibration_for(user, pk: int, *, edit: bool = False) -> Calibration:
    qs = access.visible(
        Calibration.objects.select_related("site", "trend__system_model", "model_version"), user
    )
    calibration = get_object_or_404(qs, pk=pk)
    if edit and not access.can_edit(user, calibration.site_id):
        raise PermissionDenied("viewers can read but not change measured data")
    return calibration


def engineer_site(user, site_id):
    """A site where ``user`` is an engineer: the one named (404 if not a member, 403 if a
    viewer), else the only one."""
    if site_id:
        site = get_object_or_404(access.sites_of(user), pk=site_id)
    else:
        own = list(access.sites_of(user, role=Role.ENGINEER)[:2])
        if not own:
            raise PermissionDenied("only engineers of a site upload trends")
        if len(own) != 1:
            raise Http404("choose a site")
        site = own[0]
    if not access.can_edit(user, site):
        raise PermissionDenied("only engineers of this site can do this")
    return site
