"""Trends attached to a loop and their health figures (``assessment.measured.health``).

A trend is read by the loop's own BMS point names (y, r and, if named, u); its bytes are
kept by sha256 in the database like every upload, so any host can read it again. A trend
attached in the pages or the API is stored at once and its figures are taken by a worker
(the task ``take_health`` of ``loops/tasks.py``, sent by name once the row is committed):
until then the row is pending (``LoopTrend.state``); a file that cannot be read by the
loop's points ends failed with the reason. The drop folder's own process (``dropfolder``)
takes them itself and refuses such a file.
"""

from __future__ import annotations

import logging
from datetime import UTC, datetime
from pathlib import Path

from django.conf import settings
from django.db import transaction
from django.utils import timezone

from assessment.measured.health import HealthOptions, loop_health
from assessment.measured.trends import MAX_BYTES, TrendError, read_trend, resample
from webapp.assessments import blobs
from webapp.assessments.uploads import UploadError, received
from webapp.celery import app
from webapp.loops import schedule
from webapp.loops.models import Loop, LoopTrend
from webapp.measured.models import Trend

log = logging.getLogger("webapp.loops")

#: The grid trends are read on (s) and the longest silence of a point that is no gap (s).
STEP_S = 60.0
MAX_GAP_S = 900.0
#: The worker's task that takes a stored trend's figures (by name: the web process loads
#: no task module).
TASK = "webapp.loops.tasks.take_health"


def options_of(loop: Loop) -> HealthOptions:
    c = loop.controller
    return HealthOptions(
        band=float(loop.band),
        u_min=float(c.get("u_min", 0.0)),
        u_max=float(c.get("u_max", 100.0)),
    )


def _names(loop: Loop) -> dict[str, str]:
    names = {k: (loop.points.get(k) or {}).get("name", "") for k in ("y", "r", "u")}
    if not names["y"] or not names["r"]:
        missing = "y_point" if not names["y"] else "r_point"
        raise TrendError(
            f"the loop names no {missing}: health figures need the controlled variable and "
            "its setpoint",
            code="loop_points",
        )
    return {k: v for k, v in names.items() if v}


def health_of(loop: Loop, path: Path, *, step: float = STEP_S) -> tuple[dict, float, float]:
    """The health figures of the trend at ``path`` by the loop's points, with its first and
    last grid time (s since the epoch). TrendError names what is missing."""
    names = _names(loop)
    trend = read_trend(path, points=list(names.values()))
    series = resample(trend, step=step, max_gap=MAX_GAP_S, points=list(names.values()))
    v = series.values
    u = v[names["u"]] if "u" in names else None
    health = loop_health(series.t, v[names["y"]], v[names["r"]], u, options=options_of(loop))
    out = health.to_dict()
    out["notes"] = series.notes[:20]
    return out, float(series.t[0]), float(series.t[-1])


def _stamp(t: float) -> datetime:
    return datetime.fromtimestamp(t, UTC)


def _figure(row: LoopTrend, path: Path) -> LoopTrend:
    try:
        health, start, stop = health_of(row.loop, path)
    except TrendError as exc:
        row.health, row.error = None, {"code": exc.code, "message": exc.message}
    else:
        row.health, row.error = health, None
        row.start, row.stop = _stamp(start), _stamp(stop)
    row.save()
    return row


def attach_upload(loop: Loop, uploaded, user, *, name: str = "", now: bool = False) -> LoopTrend:
    """Store an uploaded trend CSV for ``loop``; a worker takes its health figures (the row
    is pending until then). ``now``: take them here first, and refuse a file that cannot be
    read by the loop's points (UploadError naming the line or point) before it is stored."""
    with received(
        uploaded,
        max_bytes=min(settings.MAX_SERIES_BYTES, MAX_BYTES),
        folder=settings.MEDIA_ROOT,
        suffix=".csv",
        default_name="trend.csv",
    ) as got:
        health, start, stop = None, None, None
        if now:
            try:
                health, t0, t1 = health_of(loop, got.path)
            except TrendError as exc:
                raise UploadError(exc.message, code=exc.code) from None
            start, stop = _stamp(t0), _stamp(t1)
        blobs.store(got.sha256, got.path)
        row = LoopTrend.objects.create(
            loop=loop,
            name=name or got.filename,
            original_filename=got.filename,
            sha256=got.sha256,
            size_bytes=got.size_bytes,
            start=start,
            stop=stop,
            health=health,
            uploaded_by=user,
        )
    if now:
        new_trend(row)
    else:
        later(row)
    return row


def attach_trend(loop: Loop, trend: Trend, user) -> LoopTrend:
    """Attach a trend already uploaded under Measured data (same site) to ``loop``; a worker
    takes its figures."""
    if trend.site_id != loop.site_id:
        raise UploadError("that trend belongs to another site", code="trend_site")
    if blobs.local_path(trend.sha256, suffix=".csv") is None:
        raise UploadError(f"the stored trend {trend.sha256[:12]} is missing", code="trend_missing")
    row = LoopTrend.objects.create(
        loop=loop,
        trend=trend,
        name=trend.name,
        original_filename=trend.original_filename,
        sha256=trend.sha256,
        size_bytes=trend.size_bytes,
        uploaded_by=user,
    )
    later(row)
    return row


def refigure(row: LoopTrend) -> LoopTrend:
    """Take a stored trend's figures again (after the loop's band or points changed): the
    row is pending until the worker has."""
    row.health, row.error = None, None
    row.save(update_fields=["health", "error"])
    later(row)
    return row


def later(row: LoopTrend) -> None:
    """Send the task that takes ``row``'s figures once the row is committed."""
    pk = row.pk
    transaction.on_commit(lambda: _send(pk))


def _send(pk: int) -> None:
    try:
        app.signature(TASK, args=(pk,)).apply_async()
    except Exception as exc:  # noqa: BLE001 - kombu's and redis's connection errors differ
        log.warning("could not queue the health figures of loop trend %s", pk, exc_info=True)
        message = f"the task queue cannot be reached ({type(exc).__name__}); attach it again"
        LoopTrend.objects.filter(pk=pk).update(
            error={"code": "broker_unavailable", "message": message}
        )


def take_figures(row_id: int) -> LoopTrend | None:
    """The worker's part: the health figures of the stored trend ``row_id`` (or the reason
    it cannot be read by the loop's points) on its row, then the loop's re-assessment if a
    new trend makes it due. None when the row was deleted meanwhile."""
    row = LoopTrend.objects.select_related("loop", "loop__site").filter(pk=row_id).first()
    if row is None:
        return None
    path = blobs.local_path(row.sha256, suffix=".csv")
    if path is None:
        row.error = {"code": "trend_missing", "message": "the stored trend is missing"}
        row.save(update_fields=["error"])
        return row
    _figure(row, path)
    new_trend(row)
    return row


def new_trend(row: LoopTrend) -> None:
    """A loop that re-assesses on a new trend is due now (``schedule``)."""
    if row.loop.on_new_trend and row.health:
        schedule.run_due([row.loop], now=timezone.now())
