"""The live runs under the workers' watchdog (``webapp.assessments.watchdog`` calls
:func:`sweep` on every pass).

A session's loop holds a lease in the store while it runs (``store.LEASE_S``, which is
LOOPCHECK_LEASE_S: renewed by the loop at every step and while it waits for the controller,
and by the worker process that supervises it). A session the database has as running whose
lease is gone lost its worker (killed, out of memory, a Redis restarted): it is recorded as
failed with that reason, the store is told (a controller's next call, or the one waiting for
its reply, gets the end and the reason), and once no session of the run is active the run is
finished (its other scenarios and the summary), so the run ends without anyone's action. A
session cannot be redone behind its controller's back: it is resumed by a person, and the run
is summarized again then.

A run whose sessions all ended but whose finish never came (the task optimising a reference
was killed, whose chord then never completes; the finish's message lost with a Redis) is
finished too, once nothing of it moved for LEASE_S and no task optimises its references: the
finish optimises a missing reference itself. The finish holds the run's summary lease
(``watchdog.RENEWED``); one lost ``watchdog.MAX_RESENDS`` times fails the run with the reason.
"""

from __future__ import annotations

import secrets
from datetime import datetime, timedelta

from django.db.models import Max

from webapp.assessments import watchdog, workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status, TaskLease
from webapp.celery import app
from webapp.live import flow
from webapp.live import store as livestore
from webapp.live.models import LIVE_ACTIVE, LiveSession, LiveState, ScenarioPart

FINISH = "webapp.live.tasks.finish_live"
LOST = {
    "code": "live_worker_lost",
    "message": "the simulation of this session stopped (its worker was lost); resume the "
    "session to continue",
}


def sweep(now: datetime, *, idle: bool) -> list[str]:
    """Sessions in flight whose lease is gone: failed with the reason; the runs they leave
    without an active session are finished, and so are live runs whose finish was lost.
    What it did, one line per action."""
    actions, runs = _lost_sessions(now)
    for assessment_id, token in runs.items():
        if LiveSession.objects.filter(assessment_id=assessment_id, state__in=LIVE_ACTIVE).exists():
            continue  # the last session that ends finishes the run
        _send_finish(assessment_id, token, now)
        actions.append(f"assessment {assessment_id}: finished without its lost session")
    return actions + _stalled(now, done=set(runs))


def _lost_sessions(now: datetime) -> tuple[list[str], dict[int, str]]:
    # A session starts holding its lease as it is marked running; LEASE_S later it is silent.
    started_before = now - timedelta(seconds=livestore.LEASE_S)
    candidates = LiveSession.objects.filter(
        state__in=(LiveState.RUNNING, LiveState.WAITING),
        started_at__lt=started_before,
        assessment__status=Status.RUNNING,
    ).select_related("assessment")
    store = livestore.store()
    actions, runs = [], {}
    for s in candidates:
        if store.alive(s.pk):
            continue
        rows = store.rows(s.pk)  # the exchanges before the loss, kept with the session
        updated = LiveSession.objects.filter(pk=s.pk, attempt=s.attempt, state=s.state).update(
            state=LiveState.FAILED,
            error=LOST,
            finished_at=now,
            step=len(rows),
            trajectory=flow.pack(rows),
        )
        if updated:
            store.abandon(s.pk, s.attempt, LOST)
            actions.append(f"live session {s.pk}: its worker was lost, the session failed")
            runs[s.assessment_id] = s.assessment.run_token
    return actions, runs


def _send_finish(assessment_id: int, token: str, now: datetime, *, resent: int = 0) -> None:
    """Send the run's finish, and note it on the run's summary lease: the next look at the
    run waits LEASE_S from now."""
    n = Assessment.objects.filter(pk=assessment_id).values_list("n_scenarios", flat=True).first()
    TaskLease.objects.update_or_create(
        assessment_id=assessment_id,
        run_token=token,
        batch=n or 0,
        defaults={"beat_at": now, "holder": "", "done": False, "resent": resent},
        create_defaults={"beat_at": now, "indices": [], "resent": resent},
    )
    task_id = f"{workflow.summary_task_id(assessment_id, token)}-{secrets.token_hex(4)}"
    app.signature(FINISH, args=(assessment_id, token), immutable=True).apply_async(task_id=task_id)


def _stalled(now: datetime, *, done: set[int]) -> list[str]:
    """Live runs with every session ended, scenarios not all stored, nothing of them moving
    for LEASE_S and no task on their references: finished (sent again), or failed after
    MAX_RESENDS."""
    silent = now - timedelta(seconds=watchdog.LEASE_S)
    runs = (
        Assessment.objects.filter(status=Status.RUNNING, live_sessions__isnull=False)
        .exclude(live_sessions__state__in=LIVE_ACTIVE)
        .exclude(pk__in=done)
        .distinct()
        .only("pk", "run_token", "n_scenarios", "status")
    )
    store = livestore.store()
    actions = []
    for a in runs:
        if ScenarioResult.objects.filter(assessment=a).count() >= a.n_scenarios:
            continue  # the summary's own lease is the watchdog's
        lease = TaskLease.objects.filter(
            assessment=a, run_token=a.run_token, batch=a.n_scenarios
        ).first()
        if lease is not None and lease.beat_at >= silent:
            continue  # the finish runs, or was sent less than LEASE_S ago
        if store.references_held(a.pk) or _moved_since(a, silent):
            continue
        if lease is not None and lease.resent >= watchdog.MAX_RESENDS:
            actions.append(watchdog.fail_lost(a, "the live run's finish", lease.resent + 1, now))
            continue
        _send_finish(a.pk, a.run_token, now, resent=(lease.resent + 1) if lease else 1)
        actions.append(f"assessment {a.pk}: finish sent again")
    return actions


def _moved_since(a: Assessment, since: datetime) -> bool:
    """A session of the run ended, or a half of a scenario was stored, after ``since``."""
    ended = LiveSession.objects.filter(assessment=a).aggregate(t=Max("finished_at"))["t"]
    stored = ScenarioPart.objects.filter(assessment=a).aggregate(t=Max("created_at"))["t"]
    return any(t is not None and t >= since for t in (ended, stored))
