"""What the web app sends to the task queue, and asks it: the signatures of a run's tasks by
name, their revocation and their stored results, the queue's length.

The run's lifecycle (``workflow``) and the ``watchdog`` send tasks through here, so neither
imports the task bodies (``tasks``), which import them: the arrows run one way. A signature by
name resolves to the registered task where ``tasks`` is loaded (a worker); elsewhere it is sent
by name, which the broker routes the same way (``CELERY_TASK_ROUTES`` are by name).
"""

from __future__ import annotations

import logging

from celery.canvas import Signature

from webapp.celery import app

log = logging.getLogger("webapp.sending")

PLAN = "webapp.assessments.tasks.plan_assessment"
BATCH = "webapp.assessments.tasks.run_scenarios"
SUMMARY = "webapp.assessments.tasks.summarize_assessment"
SUMMARY_CHUNK = "webapp.assessments.tasks.run_summary_chunk"


def plan(assessment_id: int, token: str) -> Signature:
    """Draw the scenarios of run ``token`` and send its batches."""
    return app.signature(PLAN, args=(assessment_id, token), immutable=True)


def batch(assessment_id: int, token: str, indices: list[int]) -> Signature:
    """Run and store the scenarios ``indices`` of run ``token``."""
    return app.signature(BATCH, args=(assessment_id, token, list(indices)), immutable=True)


def summary(assessment_id: int, token: str) -> Signature:
    """Summarize run ``token`` once every scenario is stored."""
    return app.signature(SUMMARY, args=(assessment_id, token), immutable=True)


def summary_chunk(batch: str) -> Signature:
    """Take and run chunks of the summary's batch ``batch`` (webapp.assessments.fanout)."""
    return app.signature(SUMMARY_CHUNK, args=(batch,), immutable=True)


def revoke(task_ids: list[str]) -> None:
    """Tell the workers to drop these tasks (raises when the broker cannot be reached)."""
    app.control.revoke(task_ids)


def forget(task_ids: list[str]) -> None:
    """Drop the stored results of these tasks (they would stay until they expire)."""
    for task_id in task_ids:
        try:
            app.AsyncResult(task_id).forget()
        except Exception:  # noqa: BLE001 - cleanup only
            log.debug("could not forget %s", task_id, exc_info=True)


def queue_length() -> int | None:
    """Messages waiting in the task queue (None when the broker cannot tell)."""
    try:
        with app.connection_for_read() as conn:
            name = app.conf.task_default_queue
            # kombu's virtual channels (Redis, filesystem) count a queue's messages in _size;
            # a passive declare fails for a queue whose binding a restarted Redis lost.
            return int(conn.default_channel._size(name))
    except Exception:  # noqa: BLE001 - an unknown length: do not resend queued batches
        log.debug("could not read the queue length", exc_info=True)
        return None
