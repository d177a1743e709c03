"""The objects a page acts on, as the user may see them: 404 outside the user's sites (ids do
not leak), 403 for a viewer where an engineer is needed."""

from __future__ import annotations

from django.core.exceptions import PermissionDenied
from django.http import Http404
from django.shortcuts import get_object_or_404

from webapp.assessments.models import Assessment
from webapp.sites import access
from webapp.sites.models import Role, Site


def visible_assessment(request, pk: int) -> Assessment:
    """The assessment if the user belongs to its site; 404 otherwise (ids do not leak)."""
    qs = access.visible(Assessment.objects.select_related("site", "system_model"), request.user)
    return get_object_or_404(qs, pk=pk)


def editable_assessment(request, pk: int) -> Assessment:
    """As ``visible_assessment``, and 403 unless the user is an engineer of its site."""
    a = visible_assessment(request, pk)
    if not access.can_edit(request.user, a.site_id):
        raise PermissionDenied("viewers can read but not change assessments")
    return a


def engineer_site(request, site_id) -> Site:
    """A site where the user is an engineer (404 if not a member, 403 if a viewer)."""
    sites = access.sites_of(request.user)
    site = get_object_or_404(sites, pk=site_id) if site_id else None
    if site is None:
        own = list(access.sites_of(request.user, role=Role.ENGINEER)[:2])
        if not own:
            raise PermissionDenied("only engineers of a site create assessments and upload models")
        if len(own) != 1:
            raise Http404("choose a site")
        site = own[0]
    if not access.can_edit(request.user, site):
        raise PermissionDenied("only engineers of this site can do this")
    return site


def requested_site(request) -> Site:
    """The engineer's site that the form posts or the page's ?site= names."""
    return engineer_site(request, request.POST.get("site") or request.GET.get("site"))
