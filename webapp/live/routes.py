"""The Celery router of live runs (``CELERY_TASK_ROUTES``): what a live session needs goes to
the live-session queue, so that it never waits behind an assessment's batches.

- ``run_live_session``: always; it holds its worker process while the controller answers.
- ``plan_assessment`` of an assessment whose controller is external: the plan creates the
  sessions, so a live run planned behind a long batch would wait for it.

Everything else (an assessment's batches, a live run's references and its summary) goes to
the task queue. The queue is ``settings.LIVE_QUEUE``.
"""

from __future__ import annotations

from django.conf import settings

from webapp.assessments.models import Assessment
from webapp.live import flow

SESSION_TASK = "webapp.live.tasks.run_live_session"
PLAN_TASK = "webapp.assessments.tasks.plan_assessment"


def route(name: str, args, kwargs, options, task=None, **kw) -> dict | None:
    """Celery's router signature; ``{"queue": LIVE_QUEUE}`` or None (the default queue)."""
    if name == SESSION_TASK or (name == PLAN_TASK and args and _external(args[0])):
        return {"queue": settings.LIVE_QUEUE}
    return None


def _external(assessment_id: int) -> bool:
    config = Assessment.objects.filter(pk=assessment_id).values_list("config", flat=True).first()
    return flow.is_external(config)
