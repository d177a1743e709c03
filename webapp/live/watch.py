"""The live sessions under the workers' watchdog (``webapp.assessments.watchdog`` calls
:func:`sweep` on every pass).

A session's loop holds a lease in the store while it runs (``store.LEASE_S``, renewed at every
step and while it waits for the controller). A session the database has as running whose lease
is gone lost its worker (killed, out of memory, a Redis restarted): it is recorded as failed
with that reason and, once no session of the run is active, the run is finished (its other
scenarios and the summary), so the run ends without anyone's action. A session cannot be redone
behind its controller's back: it is resumed by a person, and the run is summarized again then.
"""

from __future__ import annotations

import secrets
from datetime import datetime, timedelta

from webapp.assessments import workflow
from webapp.assessments.models import Status
from webapp.celery import app
from webapp.live import store as livestore
from webapp.live.models import LIVE_ACTIVE, LiveSession, LiveState

FINISH = "webapp.live.tasks.finish_live"
LOST = {
    "code": "live_worker_lost",
    "message": "the simulation of this session stopped (its worker was lost); resume the "
    "session to continue",
}


def sweep(now: datetime, *, idle: bool) -> list[str]:
    """Sessions in flight whose lease is gone: failed with the reason; the runs they leave
    without an active session are finished. What it did, one line per action."""
    started_before = now - timedelta(seconds=2 * livestore.LEASE_S)
    candidates = LiveSession.objects.filter(
        state__in=(LiveState.RUNNING, LiveState.WAITING),
        started_at__lt=started_before,
        assessment__status=Status.RUNNING,
    ).select_related("assessment")
    actions, runs = [], {}
    for s in candidates:
        if livestore.store().alive(s.pk):
            continue
        updated = LiveSession.objects.filter(pk=s.pk, attempt=s.attempt, state=s.state).update(
            state=LiveState.FAILED, error=LOST, finished_at=now
        )
        if updated:
            actions.append(f"live session {s.pk}: its worker was lost, the session failed")
            runs[s.assessment_id] = s.assessment.run_token
    for assessment_id, token in runs.items():
        if LiveSession.objects.filter(assessment_id=assessment_id, state__in=LIVE_ACTIVE).exists():
            continue  # the last session that ends finishes the run
        task_id = f"{workflow.summary_task_id(assessment_id, token)}-{secrets.token_hex(4)}"
        app.signature(FINISH, args=(assessment_id, token), immutable=True).apply_async(
            task_id=task_id
        )
        actions.append(f"assessment {assessment_id}: finished without its lost session")
    return actions
