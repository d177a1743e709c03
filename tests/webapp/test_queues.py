"""Live sessions have a queue of their own, consumed by a worker of their own in `make run`."""

from __future__ import annotations

from django.conf import settings

from webapp.assessments.management.commands.serve import LIVE_CONCURRENCY, worker_command
from webapp.celery import app


def queue_of(task: str) -> str:
    return app.amqp.router.route({}, task)["queue"].name


def test_live_sessions_go_to_their_own_queue_and_everything_else_to_the_task_queue():
    assert (
        queue_of("webapp.live.tasks.run_live_session")
        == f"{settings.CELERY_TASK_DEFAULT_QUEUE}-live"
    )
    for task in ("run_scenarios", "plan_assessment", "summarize_assessment"):
        assert queue_of(f"webapp.assessments.tasks.{task}") == settings.CELERY_TASK_DEFAULT_QUEUE
    for task in ("run_references", "finish_live"):
        assert queue_of(f"webapp.live.tasks.{task}") == settings.CELERY_TASK_DEFAULT_QUEUE


def test_serve_starts_one_worker_per_queue(monkeypatch):
    from webapp.assessments.management.commands import serve

    started = []
    monkeypatch.setattr(serve.subprocess, "Popen", lambda cmd, **kw: started.append(cmd))
    monkeypatch.setattr(serve.time, "sleep", lambda s: None)
    serve.start_workers(2)
    queues = [cmd[cmd.index("-Q") + 1] for cmd in started]
    assert queues == [settings.CELERY_TASK_DEFAULT_QUEUE, settings.LIVE_QUEUE]
    assert started[1] == worker_command(LIVE_CONCURRENCY, queue=settings.LIVE_QUEUE, name="live@%h")
