"""Sending the tasks of a run with an external controller: the sessions' and the references'
chord when the run is planned, and again for a session that is resumed or restarted."""

from __future__ import annotations

import secrets
from collections.abc import Iterable

from celery import chord
from django.db import transaction

from webapp.assessments import workflow
from webapp.assessments.models import Assessment
from webapp.celery import app
from webapp.live import flow
from webapp.live.models import LiveSession


def on_planned(sender, assessment_id: int, token: str, config: dict, **kwargs) -> int | None:
    """``run_planned``: an external controller's run is taken over (the number of tasks
    sent); None for any other run."""
    if not flow.is_external(config):
        return None
    return launch(Assessment.objects.get(pk=assessment_id), token)


def launch(assessment: Assessment, token: str) -> int:
    """Create the sessions of a planned external assessment and send its tasks; the number
    of tasks sent (see ``flow.plan_sessions``)."""
    sessions, references = flow.plan_sessions(assessment)
    return send(assessment.pk, token, sessions, references)


def restart(session: LiveSession, *, resume: bool) -> LiveSession:
    """``flow.restart``, and its tasks sent once the transaction commits."""
    with transaction.atomic():
        again = flow.restart(session, resume=resume)
        a_id = again.session.assessment_id
        transaction.on_commit(lambda: send(a_id, again.token, [again.session], again.references))
    return again.session


def _signature(name: str, *args):
    """Task ``name`` of ``live/tasks.py`` by name: the pages that send it never import the
    task bodies, which load the engine's FMU layer."""
    return app.signature(f"webapp.live.tasks.{name}", args=args, immutable=True)


def send(assessment_id: int, token: str, sessions: Iterable[LiveSession], references) -> int:
    """The chord of the sessions' attempts and the references' batches, then finish_live;
    the number of tasks in it."""
    header = [
        _signature("run_live_session", assessment_id, token, s.pk, s.attempt).set(
            task_id=live_task_id(assessment_id, token, s.pk, s.attempt)
        )
        for s in sessions
    ]
    header += [
        _signature("run_references", assessment_id, token, batch)
        for batch in _batches(sorted(references))
    ]
    callback = _signature("finish_live", assessment_id, token).set(
        task_id=f"{workflow.summary_task_id(assessment_id, token)}-{secrets.token_hex(4)}"
    )
    if header:
        chord(header)(callback)
    else:
        callback.apply_async()
    return len(header)


def _batches(indices: list[int]) -> list[list[int]]:
    return [[indices[i] for i in b] for b in workflow.scenario_batches(len(indices))]


def live_task_id(assessment_id: int, token: str, session_id: int, attempt: int) -> str:
    return f"loopcheck-{assessment_id}-{token}-live{session_id}-{attempt}"
