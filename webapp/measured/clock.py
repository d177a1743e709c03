"""The site's local time on the measured pages: times are stored in UTC (ISO 8601 with Z, or
datetimes) and shown in the site's time zone, named beside them."""

from __future__ import annotations

from datetime import UTC, datetime
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from django.conf import settings
from django.utils import timezone

FORMAT = "%Y-%m-%d %H:%M:%S %Z"


def zone_of(site) -> ZoneInfo:
    """The site's time zone; the installation's (TIME_ZONE) when it names none or an unknown
    one."""
    for name in (getattr(site, "timezone", "") or "", settings.TIME_ZONE, "UTC"):
        try:
            return ZoneInfo(name)
        except (ZoneInfoNotFoundError, ValueError):
            continue
    return ZoneInfo("UTC")


def moment(value) -> datetime | None:
    """An ISO 8601 text (Z or an offset), an epoch number or an aware datetime as an aware
    datetime; None for what is none of them."""
    if isinstance(value, datetime):
        return value if value.tzinfo else value.replace(tzinfo=UTC)
    if isinstance(value, int | float):
        return datetime.fromtimestamp(float(value), UTC)
    if isinstance(value, str) and value:
        try:
            parsed = datetime.fromisoformat(value.replace("Z", "+00:00"))
        except ValueError:
            return None
        return parsed if parsed.tzinfo else None
    return None


def local(value, zone: ZoneInfo | None = None) -> str:
    """``value`` (see :func:`moment`) in ``zone`` (default: the active one) with the zone's
    abbreviation, e.g. "2026-10-25 02:30:00 CET"; what is no time comes back as it is."""
    at = moment(value)
    if at is None:
        return "" if value is None else str(value)
    return at.astimezone(zone or timezone.get_current_timezone()).strftime(FORMAT)


def local_naive(t: float, zone: ZoneInfo) -> str:
    """A time (s since the epoch) as the wall-clock time of ``zone``, for a plot's axis."""
    return datetime.fromtimestamp(float(t), UTC).astimezone(zone).strftime("%Y-%m-%d %H:%M:%S")
