"""Faults injected into real workers: FMUs that crash or hang, a worker killed twice on one
scenario, a Redis restarted mid-run. Each run ends with every scenario accounted for and the
worker alive; nothing is lost or left running."""

from __future__ import annotations

import time

import pytest

from tests.assessment import faulty
from tests.e2e.redis_server import sent_to_own_redis
from tests.webapp.harness import (
    TMP,
    Worker,
    fopdt_config,
    make_system_model,
    purge_queue,
    wait_ended,
    wait_for,
)
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status, TaskLease

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]

#: A short lease for the tests: lost tasks are sent again after 3 s instead of 45 s.
FAST_WATCHDOG = {"LOOPCHECK_LEASE_S": "3", "LOOPCHECK_SWEEP_S": "0.5"}


@pytest.fixture(scope="module")
def faulty_fmu():
    return faulty.build(TMP / "faulty")


def faulty_assessment(people, fmu, fault, *, fault_d: float = 0.0) -> Assessment:
    config = faulty.config(fmu, fault, fault_d=fault_d)
    system = config["system"]
    del system["fmu"]
    sm = make_system_model(people.site_a, people.engineer, name="faulty", data=fmu.read_bytes())
    return Assessment.objects.create(
        site=people.site_a, name=f"fault {fault}", config=config, system_model=sm
    )


def ended(a: Assessment, timeout: float) -> Assessment:
    return wait_ended(a, timeout=timeout)


def rows(a: Assessment) -> dict[int, ScenarioResult]:
    return {r.index: r for r in ScenarioResult.objects.filter(assessment=a)}


@pytest.mark.parametrize(
    "fault, env, message",
    [
        (faulty.CRASH, {}, "the FMU crashed with SIGSEGV in fmi2DoStep at t = 700 s"),
        (
            faulty.HANG,
            {"LOOPCHECK_SANDBOX_STALL_S": "2"},
            "no progress for 2 s in fmi2DoStep at t = 700 s: the FMU hangs",
        ),
    ],
)
def test_an_fmu_that_crashes_or_hangs_fails_its_scenarios_and_the_worker_goes_on(
    people_tx, faulty_fmu, fault, env, message
):
    purge_queue()
    a = faulty_assessment(people_tx, faulty_fmu, fault)
    worker = Worker(concurrency=1, extra_env=env)
    try:
        worker.start()
        pid = worker.proc.pid
        workflow.start(a)
        a = ended(a, timeout=120)
        alive = worker.proc.poll() is None and worker.proc.pid == pid
        log = worker.log()
    finally:
        worker.stop()
    assert a.status == Status.DONE, (a.error, log[-3000:])
    d = {r.index: r.parameters["d.value"] for r in rows(a).values()}
    for index, row in rows(a).items():
        if d[index] > 0:
            assert row.status == "failed" and row.error["message"] == message
        else:
            assert row.status == "ok"
    assert {r.status for r in rows(a).values()} == {"ok", "failed"}
    assert alive and "WorkerLostError" not in log


def test_a_scenario_whose_worker_is_killed_twice_is_failed_and_the_others_complete(
    people_tx, faulty_fmu
):
    purge_queue()
    # The scenario of the largest d hangs (and is never declared hung: the stall limit is
    # long), so each of its deliveries is in flight when the test kills the worker.
    from assessment import pipeline

    plan = pipeline.plan(faulty.config(faulty_fmu, faulty.HANG))
    d = sorted(s["parameters"]["d.value"] for s in plan["scenarios"])
    a = faulty_assessment(people_tx, faulty_fmu, faulty.HANG, fault_d=(d[-1] + d[-2]) / 2)
    env = {"LOOPCHECK_SANDBOX_STALL_S": "600", **FAST_WATCHDOG}
    worker = Worker(concurrency=1, extra_env=env)
    kills, holders = [], [""]
    try:
        worker.start()
        workflow.start(a)
        for _ in range(2):
            # A new delivery holds the hanging scenario (not the one killed before).
            lease = wait_for(
                lambda: (
                    TaskLease.objects.filter(assessment=a, current__isnull=False)
                    .exclude(holder__in=holders)
                    .filter(indices__0__in=hanging(a))
                    .first()
                ),
                timeout=90,
                what="a hanging scenario in flight",
            )
            holders.append(lease.holder)
            time.sleep(1.0)  # it is stuck, not finishing
            kills.append(lease.current)
            worker.kill()
            worker.start()
        a = ended(a, timeout=180)
    finally:
        worker.stop()
    assert a.status == Status.DONE, (a.error, worker.log()[-3000:])
    results = rows(a)
    assert len(results) == a.n_scenarios
    first = kills[0]
    assert kills == [first, first]
    assert results[first].error["code"] == "worker_lost"
    assert all(r.status == "ok" for i, r in results.items() if i != first)
    assert "lost 2 times" in results[first].error["message"]


def hanging(a: Assessment) -> list[int]:
    a.refresh_from_db()
    fault_d = a.config["system"]["parameters"]["fault_d"]
    return [s["index"] for s in a.plan or [] if s["parameters"]["d.value"] > fault_d]


@pytest.fixture()
def own_redis(tmp_path):
    with sent_to_own_redis(tmp_path / "redis") as server:
        yield server


def test_a_run_survives_a_redis_restart_that_loses_its_queue(people_tx, own_redis):
    n = 12  # the restart after the third leaves most of them to the run after it
    a = Assessment.objects.create(
        site=people_tx.site_a, name="redis restart", config=fopdt_config(n, evaluations=60)
    )
    worker = Worker(concurrency=1, extra_env={"REDIS_URL": own_redis.url, **FAST_WATCHDOG})
    try:
        worker.start()
        workflow.start(a)
        done = lambda: ScenarioResult.objects.filter(assessment=a).count()  # noqa: E731
        wait_for(lambda: done() >= 3, timeout=60, interval=0.05, what="the first scenarios")
        own_redis.restart()
        at_restart = done()
        t0 = time.monotonic()
        try:
            a = ended(a, timeout=120)
        except BaseException:
            print(worker.log()[-6000:])
            print(list(TaskLease.objects.filter(assessment=a).values()))
            print(Assessment.objects.filter(pk=a.pk).values("status", "error").first(), done())
            raise
        recovery = time.monotonic() - t0
    finally:
        worker.stop()
    assert a.status == Status.DONE, (a.error, worker.log()[-3000:])
    assert at_restart < n and sorted(rows(a)) == list(range(n))
    assert all(r.status == "ok" for r in rows(a).values())
    print(f"redis restart at {at_restart}/{n}: done {recovery:.1f} s later")


def test_a_start_while_redis_is_down_fails_with_the_reason(people_tx, own_redis):
    own_redis.stop()
    a = Assessment.objects.create(
        site=people_tx.site_a, name="no broker", config=fopdt_config(2, evaluations=10)
    )
    workflow.start(a)
    a.refresh_from_db()
    assert a.status == Status.FAILED
    assert a.error["code"] == "broker_unavailable"


def test_cancel_frees_the_process_of_a_hanging_fmu_and_the_next_run_goes_ahead(
    people_tx, faulty_fmu
):
    purge_queue()
    stuck = faulty_assessment(people_tx, faulty_fmu, faulty.HANG, fault_d=-1e300)
    after = Assessment.objects.create(
        site=people_tx.site_a, name="next", config=fopdt_config(2, evaluations=20)
    )
    worker = Worker(concurrency=1, extra_env={"LOOPCHECK_SANDBOX_STALL_S": "600"})
    try:
        worker.start()
        workflow.start(stuck)
        wait_for(
            lambda: TaskLease.objects.filter(assessment=stuck, current__isnull=False).exists(),
            timeout=60,
            what="the hanging scenario in flight",
        )
        workflow.cancel(stuck)
        workflow.start(after)
        after = ended(after, timeout=90)
        log = worker.log()
    finally:
        worker.stop()
    assert after.status == Status.DONE, log[-3000:]
    assert not ScenarioResult.objects.filter(assessment=stuck).exists()
