"""Live sessions and assessments have queues and workers of their own: a live session starts
and runs to its end while the task worker is busy with a long assessment, and an assessment
runs to its end while a live session holds the live worker (real Redis, two real workers with
one process each, gunicorn, the reference client over HTTP)."""

from __future__ import annotations

import pytest

from tests.assessment import faulty
from tests.e2e.test_faults import faulty_assessment
from tests.e2e.test_live import KP, TI, Server, live_config, run_client, sessions, start, wait_done
from tests.webapp.harness import (
    QUEUE,
    TMP,
    Worker,
    fopdt_config,
    purge_queue,
    wait_ended,
    wait_for,
)
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, Status, TaskLease
from webapp.live import flow
from webapp.live.models import LiveSession

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]


@pytest.fixture(scope="module")
def workers(django_db_setup, django_db_blocker):
    """One worker process on the task queue (whose hanging FMU is never declared hung) and
    one on the live-session queue."""
    purge_queue()
    tasks = Worker(concurrency=1, queues=(QUEUE,), extra_env={"LOOPCHECK_SANDBOX_STALL_S": "600"})
    live = Worker(concurrency=1, queues=(f"{QUEUE}-live",))
    server = None
    try:
        tasks.start()
        live.start()
        server = Server(live).start()
        yield tasks, live, server
    finally:
        if server is not None:
            server.stop()
        live.stop()
        tasks.stop()


def hanging_assessment(people) -> Assessment:
    """A built-in PID assessment whose FMU hangs in doStep at t = 700 s: its batch holds the
    task worker until it is cancelled."""
    a = faulty_assessment(people, faulty.build(TMP / "faulty"), faulty.HANG, fault_d=-1e300)
    workflow.start(a)
    return a


def in_flight(a: Assessment) -> bool:
    return TaskLease.objects.filter(assessment=a, current__isnull=False, done=False).exists()


def test_a_live_session_starts_and_ends_while_the_task_worker_is_busy(workers, people_tx):
    tasks, live, server = workers
    long = hanging_assessment(people_tx)
    wait_for(lambda: in_flight(long), timeout=90, what="the long assessment's batch in flight")

    a = start(people_tx, live_config(1))
    (session,) = sessions(a, 1)  # planned by the live worker: the task worker is busy
    done = run_client(
        server.url, *("--session", str(session.pk), "--token", session.token),
        *("--kp", str(KP), "--ti", str(TI)),
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr + live.log()[-3000:]
    assert "done, 601 steps answered" in done.stdout
    # The worker stores the session once its loop has answered the last call.
    session = wait_for(
        lambda: LiveSession.objects.filter(pk=session.pk, state="done").first(),
        timeout=30,
        what="the session stored as done",
    )
    assert session.step == 601
    # All along the long assessment's batch held the task worker.
    long.refresh_from_db()
    assert long.status == Status.RUNNING and in_flight(long)

    workflow.cancel(long)
    # The live run's reference and summary are the task queue's: they follow the long batch.
    a = wait_done(a.pk, timeout=120)
    assert a.status == Status.DONE, (a.error, tasks.log()[-3000:])
    assert a.summary["n_ok"] == 1


def test_an_assessment_runs_while_a_live_session_holds_the_live_worker(workers, people_tx):
    tasks, live, _ = workers
    a = start(people_tx, live_config(1, connect_timeout=600))
    (session,) = sessions(a, 1)

    def state() -> str:
        return flow.status_of(LiveSession.objects.get(pk=session.pk))["state"]

    wait_for(
        lambda: state() == "waiting", timeout=60, what="the session to wait for its controller"
    )

    other = Assessment.objects.create(
        site=people_tx.site_a, name="meanwhile", config=fopdt_config(2, evaluations=20)
    )
    workflow.start(other)
    other = wait_ended(other, timeout=120)
    assert other.status == Status.DONE, (other.error, tasks.log()[-3000:])
    # The session held the live worker all along, waiting for a controller.
    assert state() == "waiting"

    workflow.cancel(a)
    wait_for(lambda: state() == "cancelled", timeout=60, what="the cancelled session")
