"""Any single kill, survived: the worker is killed (SIGKILL of its whole process group) during
each phase of a run (plan, batches, summary) and after a Redis restart that lost the queue;
started again, it finishes the run without anyone's action. Each test prints the time from
the restart to the run's end.

Redis's own redelivery is out of the way (a visibility timeout of an hour, the default, on a
redis-server of the module's own: on the shared server any other test's worker hands a killed
worker's unacknowledged tasks out again after its own 30 s, kombu's unacknowledged tasks being
one hash for every queue): what brings each run back is the watchdog's leases, here with a
lease of LEASE_S seconds (45 s in production: a recovery then takes up to about LEASE_S +
SWEEP_S + a worker's start longer)."""

from __future__ import annotations

import os
import sqlite3
import time

import pytest
import redis
from django.db import connection

from tests.e2e.redis_server import sent_to_own_redis
from tests.webapp.harness import (
    QUEUE,
    TMP,
    Worker,
    fopdt_config,
    wait_ended,
    wait_for,
)
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]

#: The lease and sweep of these tests (s); LOOPCHECK_TEST_LEASE_S=45 LOOPCHECK_TEST_SWEEP_S=15
#: runs them with the production defaults.
LEASE_S = float(os.environ.get("LOOPCHECK_TEST_LEASE_S") or 6)
SWEEP_S = float(os.environ.get("LOOPCHECK_TEST_SWEEP_S") or 1)
WATCHDOG = {"LOOPCHECK_LEASE_S": f"{LEASE_S:g}", "LOOPCHECK_SWEEP_S": f"{SWEEP_S:g}"}
RECOVERY_S = 120  # every run ends within 2 minutes of the worker's restart


def new_run(people, n: int, name: str, *, lean: bool = True) -> Assessment:
    return Assessment.objects.create(
        site=people.site_a, name=name, config=fopdt_config(n, evaluations=120, lean=lean)
    )


def stored(a: Assessment) -> int:
    return ScenarioResult.objects.filter(assessment=a).count()


def status(a: Assessment) -> str:
    return Assessment.objects.values_list("status", flat=True).get(pk=a.pk)


def restart_and_finish(worker: Worker, a: Assessment, phase: str) -> float:
    """Start the killed worker again; the seconds until the run ended, which must be done
    with every scenario stored."""
    worker.start()
    t0 = time.monotonic()
    a = wait_ended(a, timeout=RECOVERY_S)
    took = time.monotonic() - t0
    assert a.status == Status.DONE, (phase, a.error, worker.log()[-3000:])
    assert stored(a) == a.n_scenarios and a.summary["n_scenarios"] == a.n_scenarios
    print(f"killed during {phase}: done {took:.1f} s after the worker's restart")
    return took


@pytest.fixture(scope="module")
def module_redis():
    with sent_to_own_redis(TMP / "kills-redis") as server:
        yield server


@pytest.fixture()
def worker(module_redis):
    redis.Redis.from_url(module_redis.url).flushall()
    env = {"REDIS_URL": module_redis.url, **WATCHDOG}
    w = Worker(concurrency=1, visibility_timeout=3600.0, extra_env=env)
    yield w
    w.stop()


def queue_length(url: str) -> int:
    return redis.Redis.from_url(url).llen(QUEUE)


def test_killed_during_the_plan(people_tx, worker):
    if connection.vendor != "sqlite":
        pytest.skip("the plan is held in flight by a write lock on the SQLite file")
    a = new_run(people_tx, 4, "killed in plan")
    workflow.start(a)  # queued; no worker runs yet
    # A write lock on the database holds the plan task in flight: it has taken its message
    # and waits to store the plan when the worker is killed.
    lock = sqlite3.connect(connection.settings_dict["NAME"], timeout=30)
    lock.execute("BEGIN IMMEDIATE")
    try:
        worker.start()
        url = worker.env()["REDIS_URL"]
        wait_for(lambda: queue_length(url) == 0, timeout=30, interval=0.05, what="the plan taken")
        time.sleep(1.0)
        worker.kill()
    finally:
        lock.rollback()
        lock.close()
    assert status(a) == Status.QUEUED
    restart_and_finish(worker, a, "the plan")


def test_killed_during_the_batches(people_tx, worker):
    n = 12
    a = new_run(people_tx, n, "killed in batches")
    worker.start()
    workflow.start(a)
    wait_for(lambda: stored(a) >= 2, timeout=90, interval=0.05, what="the first scenarios")
    worker.kill()
    assert status(a) == Status.RUNNING and stored(a) < n
    restart_and_finish(worker, a, "the batches")


def test_killed_during_the_summary(people_tx, worker):
    # The suggestion's checks at their defaults: a summary long enough to be killed under way.
    a = new_run(people_tx, 4, "killed in summary", lean=False)
    worker.start()
    workflow.start(a)
    wait_for(
        lambda: status(a) in (Status.SUMMARIZING, Status.DONE),
        timeout=120,
        interval=0.02,
        what="the summary",
    )
    worker.kill()
    assert status(a) == Status.SUMMARIZING, "the summary ended before the kill"
    restart_and_finish(worker, a, "the summary")


@pytest.fixture()
def own_redis(tmp_path):
    with sent_to_own_redis(tmp_path / "redis") as server:
        yield server


def test_killed_after_a_redis_restart(people_tx, own_redis):
    n = 12
    a = new_run(people_tx, n, "killed after redis restart")
    env = {"REDIS_URL": own_redis.url, **WATCHDOG}
    worker = Worker(concurrency=1, visibility_timeout=3600.0, extra_env=env)
    try:
        worker.start()
        workflow.start(a)
        wait_for(lambda: stored(a) >= 2, timeout=90, interval=0.05, what="the first scenarios")
        own_redis.restart()  # the queue is gone
        at_restart = stored(a)
        wait_for(lambda: stored(a) > at_restart, timeout=90, interval=0.05, what="more scenarios")
        worker.kill()
        assert status(a) == Status.RUNNING and stored(a) < n
        restart_and_finish(worker, a, "the batches after a Redis restart")
    finally:
        worker.stop()


# --------------------------------------------------------------------------- calibration


def calibration_on(people, tmp_path, screening: dict | None = None) -> int:
    """A calibration of the synthetic reheater's trend, queued through the API, with a long
    screening (``screening``: another one)."""
    from django.core.files.uploadedfile import SimpleUploadedFile

    from assessment.measured import synthetic
    from tests.e2e.test_workflow import api_for
    from tests.webapp.harness import fmu_bytes, make_system_model
    from tests.webapp.test_measured import CAL_MAPPING, calibration_request

    problem = synthetic.reheater_problem(tmp_path, hours=4.0, step=60.0)
    site = people.site_a
    model = make_system_model(site, people.engineer, name="Reheater", data=fmu_bytes("reheater"))
    api = api_for(people.engineer)
    upload = SimpleUploadedFile("trend.csv", problem["trend"].read_bytes())
    r = api.post(
        "/api/trends/",
        {
            "site": site.pk,
            "system_model": model.pk,
            "file": upload,
            "timezone": "Europe/Berlin",
            "change_of_value": ["valve"],
        },
        format="multipart",
    )
    trend = r.json()["id"]
    api.put(f"/api/trends/{trend}/mapping/", {"mapping": CAL_MAPPING}, format="json")
    r = api.post(
        "/api/calibrations/",
        # Morris screening on request: the default (cheap) path ends before a test can kill or
        # cancel it under way; 40 paths make it run for seconds.
        {
            "trend": trend,
            "request": {**calibration_request(problem), **(screening or LONG_SCREENING)},
        },
        format="json",
    )
    assert r.status_code == 201, r.json()
    return r.json()["id"]


LONG_SCREENING = {"screening": {"method": "morris", "trajectories": 40}}


def calibration_state(pk: int) -> tuple[str, float]:
    from webapp.measured.models import Calibration

    c = Calibration.objects.get(pk=pk)
    return c.status, float(c.progress.get("percent") or 0.0)


def test_killed_during_a_calibration(people_tx, worker, tmp_path):
    worker.start()
    pk = calibration_on(people_tx, tmp_path)
    wait_for(
        lambda: calibration_state(pk)[0] == "running" and calibration_state(pk)[1] > 5,
        timeout=120,
        interval=0.1,
        what="the calibration under way",
    )
    worker.kill()
    assert calibration_state(pk)[0] == "running"
    worker.start()
    t0 = time.monotonic()
    state = wait_for(
        lambda: calibration_state(pk)[0] if calibration_state(pk)[0] != "running" else None,
        timeout=RECOVERY_S + 180,  # the calibration starts over: its own run time on top
        interval=0.5,
        what="the calibration to end",
    )
    took = time.monotonic() - t0
    assert state == "done", worker.log()[-3000:]
    print(f"killed during the calibration: done {took:.1f} s after the worker's restart")


def test_a_running_calibration_is_cancelled_and_the_worker_goes_on(people_tx, worker, tmp_path):
    from tests.e2e.test_workflow import api_for

    worker.start()
    # A screening far longer than the cancel needs: on a loaded machine the 40 paths of the kill
    # test could end between the look that saw it running and the cancel. Cancelled, it costs
    # only what ran before.
    pk = calibration_on(
        people_tx, tmp_path, {"screening": {"method": "morris", "trajectories": 400}}
    )
    wait_for(
        lambda: calibration_state(pk)[0] == "running" and calibration_state(pk)[1] > 0,
        timeout=120,
        interval=0.1,
        what="the calibration under way",
    )
    api = api_for(people_tx.engineer)
    r = api.post(f"/api/calibrations/{pk}/cancel/")
    assert r.status_code == 200 and r.json()["status"] == "cancelled", r.json()
    assert api.post(f"/api/calibrations/{pk}/cancel/").status_code == 409
    # The worker is free again: a run started now ends.
    a = new_run(people_tx, 2, "after the cancel")
    workflow.start(a)
    a = wait_ended(a, timeout=RECOVERY_S)
    assert a.status == Status.DONE and calibration_state(pk)[0] == "cancelled"
