"""A loop as the user may see it (``sites/access.py``): 404 outside the user's sites, 403
for a viewer where an engineer is needed."""

from __future__ import annotations

from django.core.exceptions import PermissionDenied
from django.http import Http404
from django.shortcuts import get_object_or_404

from webapp.loops.models import Loop
from webapp.sites import access
from webapp.sites.models import Site


def loop_for(user, pk: int, *, edit: bool = False) -> Loop:
    loop = get_object_or_404(
        access.visible(Loop.objects.select_related("site", "system_model"), user), pk=pk
    )
    if edit and not access.can_edit(user, loop.site_id):
        raise PermissionDenied("viewers can read but not change loops")
    return loop


def site_for(user, site_id, *, edit: bool = False) -> Site:
    """The site named (404 if the user is not a member), else the user's only site."""
    sites = access.sites_of(user)
    if site_id:
        try:
            site = get_object_or_404(sites, pk=int(site_id))
        except (TypeError, ValueError):
            raise Http404("no such site") from None
    else:
        own = list(sites[:2])
        if len(own) != 1:
            raise Http404("choose a site")
        site = own[0]
    if edit and not access.can_edit(user, site):
        raise PermissionDenied("only engineers of this site change its loops")
    return site
