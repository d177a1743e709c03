"""A trend's time axis in the local time of a building, each instant drawn once.

Plotly's date axis knows no time zones: drawn in wall-clock time, the hour repeated when
daylight saving time ends folds back over itself (02:00-03:00 twice). Here the x data are the
UTC instants (as plotly date strings without an offset) and only the labels are local: the
ticks are whole local hours, minutes or days, each with the zone's abbreviation (``02:00
CEST``, then ``02:00 CET``), and each point's hover text is its local time. The offset is in
every label, so the repeated hour reads unambiguously in order.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from datetime import UTC, datetime, timedelta
from zoneinfo import ZoneInfo

import numpy as np

#: Tick spacings (s) to choose from: the first that gives at most ``target`` ticks.
STEPS = (
    60,
    300,
    600,
    900,
    1800,
    3600,
    2 * 3600,
    3 * 3600,
    6 * 3600,
    12 * 3600,
    86400,
    2 * 86400,
    7 * 86400,
    14 * 86400,
    28 * 86400,
)
_FORMAT = "%Y-%m-%d %H:%M:%S"


def utc(t: float) -> str:
    """An instant (s since the epoch) as a plotly date string in UTC (no offset)."""
    return datetime.fromtimestamp(float(t), UTC).strftime(_FORMAT)


def local_label(t: float, zone: ZoneInfo) -> str:
    """An instant as the wall-clock time of ``zone`` with the zone's abbreviation."""
    return datetime.fromtimestamp(float(t), UTC).astimezone(zone).strftime(f"{_FORMAT} %Z")


def hover(times: Iterable[float], zone: ZoneInfo) -> list[str]:
    """Each instant's local time, for the points' hover text."""
    return [local_label(t, zone) for t in times]


def _step(span: float, target: int) -> int:
    for step in STEPS:
        if span / step <= target:
            return step
    return STEPS[-1] * math.ceil(span / (STEPS[-1] * target))


def _instants(naive: datetime, zone: ZoneInfo) -> list[float]:
    """The instants whose wall-clock time in ``zone`` is ``naive``: none in the hour skipped
    when DST starts, two in the hour repeated when it ends."""
    out = []
    for fold in (0, 1):
        at = naive.replace(tzinfo=zone, fold=fold)
        t = at.timestamp()
        if datetime.fromtimestamp(t, UTC).astimezone(zone).replace(tzinfo=None) == naive:
            out.append(t)
    return sorted(set(out))


def ticks(start: float, stop: float, zone: ZoneInfo, *, target: int = 8) -> list[float]:
    """Instants between ``start`` and ``stop`` (s since the epoch) at whole local times: a
    multiple of the spacing since local midnight (days: at local midnight)."""
    if not stop > start:
        return [float(start)]
    step = _step(stop - start, target)
    first = datetime.fromtimestamp(start, UTC).astimezone(zone).replace(tzinfo=None)
    midnight = first.replace(hour=0, minute=0, second=0, microsecond=0)
    if step >= 86400:
        naive, delta = midnight, timedelta(days=step // 86400)
    else:
        since = (first - midnight).total_seconds()
        naive, delta = midnight + timedelta(seconds=step * (since // step)), timedelta(seconds=step)
    out: list[float] = []
    # wall-clock time runs at most an hour behind the instants (the repeated hour)
    while naive.replace(tzinfo=zone).timestamp() <= stop + 3600.0:
        out += [t for t in _instants(naive, zone) if start <= t <= stop]
        naive += delta
    return sorted(set(out))


def _tick_text(values: list[float], zone: ZoneInfo) -> list[str]:
    """Local hh:mm and the zone's abbreviation; the date too at the first tick of each day."""
    out, day = [], None
    for t in values:
        local = datetime.fromtimestamp(t, UTC).astimezone(zone)
        clock = local.strftime("%H:%M %Z")
        date = local.strftime("%Y-%m-%d")
        out.append(clock if date == day else f"{clock}<br>{date}")
        day = date
    return out


def axis(times: np.ndarray | list[float], zone: ZoneInfo, *, target: int = 8) -> dict:
    """A plotly x axis (``fig.update_xaxes(**axis(...))``) for x data ``[utc(t) for t in
    times]``: its ticks at whole local times, labelled with the zone's abbreviation."""
    times = np.asarray(times, dtype=float)
    if times.size == 0:
        return {"type": "date"}
    values = ticks(float(times.min()), float(times.max()), zone, target=target)
    return {
        "type": "date",
        "tickmode": "array",
        "tickvals": [utc(t) for t in values],
        "ticktext": _tick_text(values, zone),
    }
