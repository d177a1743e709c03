"""The lease of a calibration task, swept by the workers' watchdog
(``webapp.assessments.watchdog``, which calls :func:`sweep` on every pass).

A worker process that starts a calibration holds its lease (``Calibration.holder``) and a
thread of that process renews it (``beat_at``) every few seconds until the task returns. A
running calibration whose lease went silent for LEASE_S seconds lost its worker (killed, out of
memory): it is sent again and starts over; one lost ``MAX_RESENDS`` times fails with that
reason. A queued one whose message was lost (a Redis restarted without its data) is sent again
once the queue is empty and nothing moves. Nothing a person must do.
"""

from __future__ import annotations

import logging
import threading
import uuid
from datetime import datetime, timedelta

from celery.signals import task_postrun, task_prerun
from django.conf import settings
from django.db import connection
from django.utils import timezone

from webapp.celery import app
from webapp.measured.models import Calibration, CalibrationStatus

log = logging.getLogger("webapp.measured")

TASK = "webapp.measured.tasks.run_calibration"
LEASE_S = settings.LEASE_S
BEAT_S = min(5.0, LEASE_S / 4)
MAX_RESENDS = 3
_renewals: dict[str, tuple[threading.Event, int, str]] = {}


def send(pk: int, *, again: int = 0) -> None:
    """Queue calibration ``pk`` (``again``: the how-manieth resend, for a task id of its own)."""
    suffix = f"-{again}" if again else ""
    app.signature(TASK).apply_async((pk,), task_id=f"loopcheck-calibration-{pk}{suffix}")


@task_prerun.connect
def _hold(task_id: str | None = None, task=None, args=None, **_) -> None:
    if task is None or task.name != TASK or not args:
        return
    pk, holder = args[0], uuid.uuid4().hex
    active = (CalibrationStatus.QUEUED, CalibrationStatus.RUNNING)
    Calibration.objects.filter(pk=pk, status__in=active).update(
        holder=holder, beat_at=timezone.now()
    )
    stop = threading.Event()
    _renewals[task_id] = (stop, pk, holder)
    threading.Thread(
        target=_renew, args=(pk, holder, stop), name="loopcheck-lease", daemon=True
    ).start()


def _renew(pk: int, holder: str, stop: threading.Event) -> None:
    try:
        while not stop.wait(BEAT_S):
            try:
                Calibration.objects.filter(pk=pk, holder=holder).update(beat_at=timezone.now())
            except Exception:  # noqa: BLE001 - a busy database: the next beat tries again
                log.debug("could not renew the lease of calibration %s", pk, exc_info=True)
    finally:
        connection.close()


@task_postrun.connect
def _release(task_id: str | None = None, **_) -> None:
    held = _renewals.pop(task_id, None)
    if held is None:
        return
    stop, pk, holder = held
    stop.set()
    Calibration.objects.filter(pk=pk, holder=holder).update(holder="", beat_at=timezone.now())


def sweep(now: datetime, *, idle: bool) -> list[str]:
    """One pass over the calibrations in flight; what it did, one line per action. ``idle``:
    the queue is empty and no task moves (a queued calibration is then lost)."""
    silent = now - timedelta(seconds=LEASE_S)
    actions = []
    running = Calibration.objects.filter(status=CalibrationStatus.RUNNING, beat_at__lt=silent)
    for c in running.only("pk", "beat_at", "resent"):
        actions.append(_lost(c, now, "running"))
    if idle:
        queued = Calibration.objects.filter(
            status=CalibrationStatus.QUEUED, created_at__lt=silent, holder=""
        ).exclude(beat_at__gte=silent)
        for c in queued.only("pk", "beat_at", "resent"):
            actions.append(_lost(c, now, "queued"))
    return [a for a in actions if a]


def _lost(c: Calibration, now: datetime, state: str) -> str:
    if c.resent >= MAX_RESENDS:
        error = {
            "code": "tasks_lost",
            "message": f"the calibration's task was lost {c.resent + 1} times (no worker "
            "finished it: workers stopped or killed?)",
        }
        Calibration.objects.filter(pk=c.pk, status=state).update(
            status=CalibrationStatus.FAILED, error=error, finished_at=now
        )
        return f"calibration {c.pk}: failed, its task lost"
    updated = Calibration.objects.filter(pk=c.pk, beat_at=c.beat_at, status=state).update(
        resent=c.resent + 1, beat_at=now, holder=""
    )
    if not updated:  # another worker's sweep took it
        return ""
    send(c.pk, again=c.resent + 1)
    return f"calibration {c.pk}: sent again"
