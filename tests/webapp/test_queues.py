"""Live sessions have a queue of their own, consumed by a worker of their own in `make run`:
the sessions and the plans that create them go there, everything else to the task queue."""

from __future__ import annotations

import pytest
from django.conf import settings

from tests.webapp.harness import QUEUE
from webapp.assessments.management.commands.serve import LIVE_CONCURRENCY, worker_command
from webapp.assessments.models import Assessment
from webapp.celery import app

PLAN = "webapp.assessments.tasks.plan_assessment"


def queue_of(task: str, *args) -> str:
    return app.amqp.router.route({}, task, args)["queue"].name


def test_live_sessions_go_to_their_own_queue_and_everything_else_to_the_task_queue():
    assert settings.LIVE_QUEUE == f"{QUEUE}-live" and settings.CELERY_TASK_DEFAULT_QUEUE == QUEUE
    assert queue_of("webapp.live.tasks.run_live_session") == f"{QUEUE}-live"
    for task in ("run_scenarios", "summarize_assessment"):
        assert queue_of(f"webapp.assessments.tasks.{task}") == QUEUE
    for task in ("run_references", "finish_live"):
        assert queue_of(f"webapp.live.tasks.{task}") == QUEUE


@pytest.mark.django_db
def test_the_plan_of_a_live_run_goes_to_the_live_queue_and_any_other_plan_to_the_task_queue(
    people,
):
    def assessment(controller: dict) -> int:
        config = {"controller": controller}
        return Assessment.objects.create(site=people.site_a, name="q", config=config).pk

    assert queue_of(PLAN, assessment({"type": "external"}), "token") == f"{QUEUE}-live"
    assert queue_of(PLAN, assessment({"type": "pid", "kp": 1.0}), "token") == QUEUE
    assert queue_of(PLAN, 10**9, "token") == QUEUE  # deleted meanwhile: its task does nothing


def test_serve_starts_one_worker_per_queue(monkeypatch):
    from webapp.assessments.management.commands import serve

    started = []
    monkeypatch.setattr(serve.subprocess, "Popen", lambda cmd, **kw: started.append(cmd))
    monkeypatch.setattr(serve.time, "sleep", lambda s: None)
    serve.start_workers(2)
    queues = [cmd[cmd.index("-Q") + 1] for cmd in started if "worker" in cmd]
    assert queues == [settings.CELERY_TASK_DEFAULT_QUEUE, settings.LIVE_QUEUE]
    assert started[2] == serve.beat_command()  # the periodic tasks (the loops' check)
    assert started[1] == worker_command(LIVE_CONCURRENCY, queue=settings.LIVE_QUEUE, name="live@%h")
