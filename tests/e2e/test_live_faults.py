"""A live session on an FMU that crashes or hangs: the session runs in a sandbox like an
assessment's batch, so the fault ends that session failed with the reason, the controller's
pending call is answered with it, and the worker goes on (a real worker, real Redis, gunicorn,
the reference client over HTTP, the faulty C FMU of tests/assessment/faulty)."""

from __future__ import annotations

import pytest

from tests.assessment import faulty
from tests.e2e.test_live import (
    KP,
    TI,
    Server,
    live_config,
    run_client,
    sessions,
    start,
    wait_done,
)
from tests.webapp.harness import TMP, Worker, make_system_model, purge_queue
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status
from webapp.live import flow

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]

STALL_S = 5  # the sandbox's limit of no progress (s): a hang is found after this long
T_FAULT = 700.0  # the FMU's fault from this time on (s); the live window is 300-900 s


@pytest.fixture(scope="module")
def worker(django_db_setup, django_db_blocker):
    purge_queue()
    w = Worker(concurrency=2, extra_env={"LOOPCHECK_SANDBOX_STALL_S": str(STALL_S)}).start()
    yield w
    w.stop()


@pytest.fixture(scope="module")
def server(worker):
    s = Server(worker).start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def faulty_fmu():
    return faulty.build(TMP / "faulty")


def faulty_live(people, fmu, fault: int) -> Assessment:
    config = faulty.config(fmu, fault, fault_time=T_FAULT)
    del config["system"]["fmu"]  # the uploaded FMU, as the web runs it
    config["doe"]["n_scenarios"] = 1
    config["controller"] = {"type": "external", "step_timeout": 60}
    sm = make_system_model(people.site_a, people.engineer, name="faulty", data=fmu.read_bytes())
    a = Assessment.objects.create(
        site=people.site_a, name=f"live fault {fault}", config=config, system_model=sm
    )
    workflow.start(a)
    return a


@pytest.mark.parametrize(
    "fault, message",
    [
        (faulty.CRASH, "the FMU crashed with SIGSEGV in fmi2DoStep at t = 700 s"),
        (faulty.HANG, f"no progress for {STALL_S} s in fmi2DoStep at t = 700 s: the FMU hangs"),
    ],
)
def test_a_crash_or_hang_of_the_fmu_ends_the_session_with_the_reason_and_the_worker_goes_on(
    server, worker, people_tx, faulty_fmu, fault, message
):
    pid = worker.proc.pid
    a = faulty_live(people_tx, faulty_fmu, fault)
    (session,) = sessions(a, 1)
    done = run_client(
        server.url, *("--session", str(session.pk), "--token", session.token),
        *("--kp", str(KP), "--ti", str(TI)),
    )  # fmt: skip
    # The client's call for the step at t = 700 s is answered with the end and its reason.
    assert done.returncode == 1, done.stdout + done.stderr + worker.log()[-3000:]
    assert "failed, 401 steps answered" in done.stdout and message in done.stdout, done.stdout

    a = wait_done(a.pk)
    session.refresh_from_db()
    assert session.state == "failed" and session.error["message"] == message
    # Every exchange before the fault is kept: the steps at t = 300 .. 699 s.
    rows = flow.trajectory_rows(session)
    assert session.step == len(rows) == int(T_FAULT - 300)
    assert [r[1] for r in rows] == [300.0 + k for k in range(len(rows))]
    assert a.status == Status.DONE
    (row,) = ScenarioResult.objects.filter(assessment=a)
    assert row.status == "failed" and row.error["message"] == message
    # The worker process survived and takes the next session.
    assert worker.proc.poll() is None and worker.proc.pid == pid
    assert "WorkerLostError" not in worker.log()


def test_the_worker_runs_a_sound_session_after_the_faults(server, worker, people_tx):
    a = start(people_tx, live_config(1))
    (session,) = sessions(a, 1)
    done = run_client(
        server.url, *("--session", str(session.pk), "--token", session.token),
        *("--kp", str(KP), "--ti", str(TI)),
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr + worker.log()[-3000:]
    assert wait_done(a.pk).status == Status.DONE
