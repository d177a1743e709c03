"""Celery tasks of a run with an external controller: thin wrappers around ``flow``.

chord(run_live_session per scenario + run_references per batch) -> finish_live, sent by
``launch``. ``run_live_session`` goes to the live-session queue (``CELERY_TASK_ROUTES``): it
holds its worker process while the controller answers, so assessments never wait behind it.
"""

from __future__ import annotations

import logging

from celery import shared_task
from django.utils import timezone

from webapp.assessments.tasks import _RETRY, _current, summarize_assessment
from webapp.live import flow
from webapp.live.models import LiveSession, LiveState

log = logging.getLogger("webapp.live")


@shared_task(bind=True, acks_late=False, **_RETRY)
def run_live_session(self, assessment_id: int, token: str, session_id: int, attempt: int) -> int:
    """Drive one attempt of a live session (the master loop waits for the controller).

    Acknowledged on receipt, not late: a live session cannot be redone behind the
    controller's back; if its worker is lost the session shows it and can be resumed.
    """
    a = _current(assessment_id, token, ("resolved_config", "plan"))
    if a is None:
        return 0
    try:
        outcome = flow.run_session(a, session_id, attempt)
    except Exception:
        log.exception("live session %s of assessment %s raised", session_id, assessment_id)
        LiveSession.objects.filter(pk=session_id, attempt=attempt).update(
            state=LiveState.FAILED,
            error={"code": "internal_error", "message": "the session's simulation crashed"},
            finished_at=timezone.now(),
        )
        return 0
    return 0 if outcome is None else 1


@shared_task(bind=True, acks_late=True, **_RETRY)
def run_references(self, assessment_id: int, token: str, indices: list[int]) -> int:
    """Optimise the reference PIDs of scenarios ``indices`` of a live assessment."""
    a = _current(assessment_id, token, ("resolved_config", "plan"))
    if a is None:
        return 0
    return flow.run_references(a, indices)


@shared_task(bind=True, acks_late=True, ignore_result=True, **_RETRY)
def finish_live(self, assessment_id: int, token: str) -> bool:
    """After the tasks of a live run: results for the sessions that ended badly, then the
    summary, unless a session still runs (its own finish_live comes after it)."""
    a = _current(assessment_id, token, ("resolved_config", "plan", "n_scenarios"))
    if a is None or not flow.finish(a):
        return False
    return summarize_assessment(assessment_id, token)
