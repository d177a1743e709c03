"""A live session whose worker was lost (the database has it running, the store holds no lease
of its loop) is failed with the reason by the watchdog, and a run left without an active
session is finished by a task sent then; a session whose loop holds its lease is left alone."""

from __future__ import annotations

from datetime import timedelta

import pytest
import redis
from django.utils import timezone

from tests.webapp.harness import QUEUE, REDIS_URL, fopdt_config, purge_queue
from webapp.assessments import watchdog
from webapp.assessments.models import Assessment, Status
from webapp.live import flow as liveflow
from webapp.live import store as livestore
from webapp.live.models import LiveSession, LiveState

pytestmark = [pytest.mark.django_db, pytest.mark.redis]


@pytest.fixture
def live_run(people):
    purge_queue()
    config = fopdt_config(2)
    config["controller"] = {"type": "external"}
    a = Assessment.objects.create(
        site=people.site_a,
        name="live",
        config=config,
        status=Status.RUNNING,
        run_token="l" * 32,
        n_scenarios=2,
    )
    long_ago = timezone.now() - timedelta(seconds=10 * livestore.LEASE_S)
    sessions = [
        LiveSession.objects.create(
            assessment=a,
            index=i,
            token=liveflow.new_token(),
            state=LiveState.RUNNING,
            started_at=long_ago,
        )
        for i in range(2)
    ]
    for s in sessions:  # no loop holds a lease
        redis.Redis.from_url(REDIS_URL).delete(lease_key(s))
    return a, sessions


def lease_key(session: LiveSession) -> str:
    """The store's key of the session loop's lease."""
    return f"{livestore.store()._keys(session.pk)[1]}:lease"


def queued() -> list[bytes]:
    return redis.Redis.from_url(REDIS_URL).lrange(QUEUE, 0, -1)


def test_a_session_without_its_lease_is_failed_and_the_run_finished(live_run):
    a, (lost, alive) = live_run
    # The second session's loop is alive: it holds its lease.
    redis.Redis.from_url(REDIS_URL).set(lease_key(alive), 1, ex=60)
    assert livestore.store().alive(alive.pk) and not livestore.store().alive(lost.pk)
    actions = watchdog.sweep()
    assert f"live session {lost.pk}: its worker was lost, the session failed" in actions
    lost.refresh_from_db()
    assert lost.state == LiveState.FAILED and lost.error["code"] == "live_worker_lost"
    assert not queued()  # the other session still runs: it finishes the run when it ends
    alive.refresh_from_db()
    assert alive.state == LiveState.RUNNING


def test_the_last_lost_session_finishes_the_run(live_run):
    a, sessions = live_run
    actions = watchdog.sweep()
    assert f"assessment {a.pk}: finished without its lost session" in actions
    assert all(s.state == LiveState.FAILED for s in LiveSession.objects.filter(assessment=a))
    (message,) = queued()
    assert b"webapp.live.tasks.finish_live" in message
    assert watchdog.sweep() == []  # once
