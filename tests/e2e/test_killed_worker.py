"""A worker killed in the middle of an assessment loses at most the scenarios in flight: after a
restart the assessment completes with every scenario, each stored once."""

from __future__ import annotations

import time

import pytest

from tests.e2e.test_faults import FAST_WATCHDOG
from tests.webapp.harness import Worker, fopdt_config, purge_queue, wait_ended, wait_for
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status

pytestmark = [pytest.mark.redis, pytest.mark.django_db(transaction=True)]


def test_killed_worker_restarted_completes_every_scenario(people_tx):
    purge_queue()
    # A short visibility timeout so that Redis may hand the dead worker's tasks out again soon,
    # and a short lease so that the watchdog sends its scenarios again soon where Redis does
    # not (kombu's unacknowledged tasks are one hash for the shared server, restored by
    # whichever consumer gets to it): at the 45 s default lease the run ends about 50 s after
    # the restart, at this one in a few seconds.
    worker = Worker(concurrency=1, visibility_timeout=4.0, extra_env=FAST_WATCHDOG)
    # Enough scenarios that the kill after the third leaves most of them to the restart.
    n = 12
    a = Assessment.objects.create(
        site=people_tx.site_a, name="survives", config=fopdt_config(n, evaluations=60)
    )
    try:
        worker.start()
        workflow.start(a)
        done = lambda: ScenarioResult.objects.filter(assessment=a).count()  # noqa: E731
        wait_for(lambda: done() >= 3, timeout=60, interval=0.05, what="the first scenarios")
        worker.kill()
        at_kill = done()
        time.sleep(1.0)
        assert done() == at_kill, "the killed worker still wrote results"
        a.refresh_from_db()
        assert a.status == Status.RUNNING and at_kill < n

        worker.start()
        t0 = time.monotonic()
        a = wait_ended(a, timeout=180)
        print(f"killed at {at_kill}/{n}: done {time.monotonic() - t0:.1f} s after the restart")
    finally:
        worker.stop()
    assert a.status == Status.DONE, (a.error, worker.log()[-3000:])
    rows = list(ScenarioResult.objects.filter(assessment=a).order_by("index"))
    assert [r.index for r in rows] == list(range(n))
    assert all(r.status == "ok" and r.eta is not None for r in rows)
    assert a.summary["n_scenarios"] == n and a.summary["n_ok"] == n
