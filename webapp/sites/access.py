"""Who may see and change what: every query of site data goes through these functions.

Objects of a site the user does not belong to do not exist for that user (404, never 403, so
that ids do not leak); viewers read, engineers also create, upload, run and cancel.
"""

from __future__ import annotations

from django.db.models import QuerySet

from webapp.sites.models import Membership, Role, Site


def sites_of(user, *, role: str | None = None) -> QuerySet[Site]:
    """The sites ``user`` belongs to (with ``role`` if given)."""
    if not user.is_authenticated:
        return Site.objects.none()
    memberships = Membership.objects.filter(user=user)
    if role is not None:
        memberships = memberships.filter(role=role)
    return Site.objects.filter(pk__in=memberships.values("site_id"))


def visible(queryset: QuerySet, user) -> QuerySet:
    """``queryset`` (a model with a ``site`` foreign key) limited to the sites of ``user``."""
    return queryset.filter(site__in=sites_of(user))


def role_at(user, site: Site | int) -> str | None:
    """The role of ``user`` at ``site``, or None when not a member."""
    if not user.is_authenticated:
        return None
    site_id = site.pk if isinstance(site, Site) else site
    return (
        Membership.objects.filter(user=user, site_id=site_id).values_list("role", flat=True).first()
    )


def can_edit(user, site: Site | int) -> bool:
    """True when ``user`` is an engineer at ``site`` (create, upload, start, cancel)."""
    return role_at(user, site) == Role.ENGINEER
