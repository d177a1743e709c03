"""The leases of a run and the watchdog's sweep, without a worker: a silent lease held by a
delivery is sent again, one lost too often fails the run with the reason, a second delivery of
a batch that runs elsewhere does nothing, and a run that is not moving shows no time left."""

from __future__ import annotations

from datetime import timedelta

import pytest
import redis
from django.utils import timezone

from tests.webapp.harness import QUEUE, REDIS_URL, fopdt_config, purge_queue
from webapp.assessments import watchdog
from webapp.assessments.models import Assessment, Status, TaskLease

pytestmark = [pytest.mark.django_db, pytest.mark.redis]


@pytest.fixture()
def running(people):
    purge_queue()
    now = timezone.now()
    a = Assessment.objects.create(
        site=people.site_a,
        name="r",
        config=fopdt_config(4),
        status=Status.RUNNING,
        run_token="t" * 32,
        n_scenarios=4,
        started_at=now - timedelta(seconds=100),
    )
    watchdog.plant(a.pk, a.run_token, [[0], [1], [2], [3]])
    return a


def silence(a, seconds: float) -> None:
    TaskLease.objects.filter(assessment=a).update(
        beat_at=timezone.now() - timedelta(seconds=seconds)
    )


def queued() -> int:
    return redis.Redis.from_url(REDIS_URL).llen(QUEUE)


def test_a_silent_lease_held_by_a_delivery_is_sent_again(running):
    held = watchdog.take(running.pk, running.run_token, [1])
    held.running(1)
    TaskLease.objects.exclude(batch=1).update(done=True)
    silence(running, watchdog.LEASE_S + 1)
    assert watchdog.sweep() == [f"assessment {running.pk}: scenario 1 sent again"]
    assert queued() == 1
    assert watchdog.sweep() == []  # the next sweep waits LEASE_S from the resend


def test_a_second_delivery_of_a_batch_that_runs_does_nothing(running):
    held = watchdog.take(running.pk, running.run_token, [2])
    held.running(2)
    assert watchdog.take(running.pk, running.run_token, [2]) is None


def test_a_scenario_lost_twice_in_flight_is_named_for_failing(running):
    for _ in range(watchdog.MAX_LOSSES):
        held = watchdog.take(running.pk, running.run_token, [3])
        assert held.lost is None
        held.running(3)
        silence(running, watchdog.LEASE_S + 1)  # its worker is gone
    assert watchdog.take(running.pk, running.run_token, [3]).lost == 3


def test_a_batch_lost_after_every_resend_fails_the_run_with_the_reason(running):
    TaskLease.objects.exclude(batch=0).update(done=True)
    TaskLease.objects.filter(batch=0).update(holder="x", current=0, resent=watchdog.MAX_RESENDS)
    silence(running, watchdog.LEASE_S + 1)
    watchdog.sweep()
    running.refresh_from_db()
    assert running.status == Status.FAILED and running.error["code"] == "tasks_lost"
    assert "scenario 0 was lost 4 times" in running.error["message"]


def test_queued_batches_are_not_lost_while_the_queue_holds_messages(running):
    from webapp.assessments.tasks import run_scenarios

    run_scenarios.si(running.pk, "other", [0]).apply_async()  # a message waits in the queue
    silence(running, watchdog.LEASE_S + 1)
    assert watchdog.sweep() == []


def test_a_run_that_is_not_moving_shows_no_time_left(running):
    assert running.progress(2)["time_left_s"] is not None
    silence(running, watchdog.LEASE_S + 1)
    p = running.progress(2)
    assert p["time_left_s"] is None and p["stalled"] is True


def test_a_run_queued_while_the_queue_is_empty_gets_its_plan_sent_again(people):
    purge_queue()
    a = Assessment.objects.create(
        site=people.site_a,
        name="q",
        config=fopdt_config(2),
        status=Status.QUEUED,
        run_token="q" * 32,
        queued_at=timezone.now() - timedelta(seconds=watchdog.LEASE_S + 1),
    )
    assert watchdog.sweep() == [f"assessment {a.pk}: plan sent again"]
    assert queued() == 1
    assert watchdog.sweep() == []  # the queue holds it now


def store_all(a: Assessment) -> None:
    """A result (failed, which is quick to make) for every scenario of ``a``."""
    from assessment.contract import failed_result
    from webapp.assessments import workflow

    for i in range(a.n_scenarios):
        scenario = {"index": i, "parameters": {}}
        workflow.store_scenario(a.pk, failed_result(scenario, {"code": "x", "message": "y"}))


def summarizing(a: Assessment) -> Assessment:
    """Every scenario stored and the summary started: the run is summarizing."""
    store_all(a)
    TaskLease.objects.filter(assessment=a).update(done=True)
    Assessment.objects.filter(pk=a.pk).update(status=Status.SUMMARIZING)
    a.refresh_from_db()
    return a


class _Task:
    name = "webapp.assessments.tasks.summarize_assessment"


def test_a_summary_holds_a_lease_while_it_runs_and_releases_it(running):
    a = summarizing(running)
    watchdog._hold(task_id="s1", task=_Task(), args=(a.pk, a.run_token))
    lease = TaskLease.objects.get(assessment=a, batch=a.n_scenarios)
    assert lease.holder and not lease.done and lease.indices == []
    watchdog._release(task_id="s1", state="RETRY")  # retried: still due
    lease.refresh_from_db()
    assert not lease.holder and not lease.done
    watchdog._hold(task_id="s2", task=_Task(), args=(a.pk, a.run_token))
    watchdog._release(task_id="s2", state="SUCCESS")
    lease.refresh_from_db()
    assert lease.done and not lease.holder


def test_a_summary_whose_worker_was_killed_is_sent_again_and_fails_the_run_at_last(running):
    a = summarizing(running)
    watchdog._hold(task_id="s", task=_Task(), args=(a.pk, a.run_token))
    watchdog._renewals.pop("s")[0].set()  # its process was killed: no more beats
    assert watchdog.sweep() == []  # alive until the lease goes silent
    for _ in range(watchdog.MAX_RESENDS):
        silence(a, watchdog.LEASE_S + 1)
        assert watchdog.sweep() == [f"assessment {a.pk}: summary sent again"]
    assert queued() == watchdog.MAX_RESENDS
    silence(a, watchdog.LEASE_S + 1)
    assert watchdog.sweep() == [f"assessment {a.pk}: failed, the summary lost"]
    a.refresh_from_db()
    assert a.status == Status.FAILED and a.error["code"] == "tasks_lost"
    assert "the summary was lost 4 times" in a.error["message"]


def test_a_summary_that_never_started_is_sent_once_its_batches_are_silent(running):
    store_all(running)
    TaskLease.objects.filter(assessment=running).update(done=True)
    assert watchdog.sweep() == []
    silence(running, watchdog.LEASE_S + 1)
    assert watchdog.sweep() == [f"assessment {running.pk}: summary sent again"]
    assert watchdog.sweep() == []  # the summary's lease waits LEASE_S from now
    assert TaskLease.objects.get(assessment=running, batch=4).resent == 1
