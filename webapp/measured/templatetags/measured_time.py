"""``{{ value|local_time }}``: a stored UTC time in the page's time zone (the site's), or in
the zone named by the argument (``{{ value|local_time:site.timezone }}``)."""

from __future__ import annotations

from types import SimpleNamespace

from django import template

from webapp.measured import clock

register = template.Library()


@register.filter
def local_time(value, zone: str = "") -> str:
    return clock.local(value, clock.zone_of(SimpleNamespace(timezone=zone)) if zone else None)
