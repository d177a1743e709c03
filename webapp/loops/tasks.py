"""Celery tasks of the loops: the periodic check that re-assesses every loop that is due, and
the health figures of a trend attached to a loop (``watching``)."""

from __future__ import annotations

from celery import shared_task
from django.db import InterfaceError, OperationalError
from django.utils import timezone
from django.utils.dateparse import parse_datetime

from webapp.loops import schedule, watching
from webapp.loops.models import Loop


@shared_task(ignore_result=False)
def check_loops(now: str | None = None) -> dict:
    """Record what changed for finished runs, then start the runs that are due. ``now`` (ISO
    8601) stands for the clock: the periodic schedule leaves it out."""
    moment = parse_datetime(now) if now else timezone.now()
    loops = list(Loop.objects.select_related("site", "system_model"))
    recorded = sum(schedule.record_changes(loop) for loop in loops)
    started = schedule.run_due(loops, now=moment)
    return {"started": [run.assessment_id for run in started], "recorded": recorded}


@shared_task(
    acks_late=True,
    ignore_result=True,
    autoretry_for=(OperationalError, InterfaceError),
    retry_backoff=1,
    max_retries=5,
)
def take_health(row_id: int) -> None:
    """The health figures of a trend attached to a loop, stored on its row (``watching``)."""
    watching.take_figures(row_id)
