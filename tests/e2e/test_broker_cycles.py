"""The embedded broker under a worker killed at random points: 1,000 tasks sent and consumed,
and the worker never dies of the broker (kombu's filesystem transport crashed the restarted
worker on a half-written message).

Every task a killed worker held unacknowledged is delivered again, and none is lost: kombu's
Redis transport pops a message and records it as unacknowledged in two steps, and a SIGKILL in
between lost it; the workers' transport (webapp.transport) moves it into the consumer's
inflight list in one step instead, and a dead consumer's inflight list goes back to the queue.
It does so for a worker on one queue, as `make run` starts them."""

from __future__ import annotations

import random

import pytest

from tests.webapp.harness import QUEUE, TMP, Worker, reconfigure, wait_for
from webapp import broker, transport

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]

N = 1000
KILLS = 6


@pytest.fixture()
def embedded():
    from webapp.celery import app

    var = TMP / "cycles-var"
    server = broker.start(var)
    before = {k: app.conf[k] for k in ("broker_url", "result_backend")}
    url = broker.url(var)
    reconfigure(broker_url=broker.for_celery(url), result_backend=broker.for_celery(url))
    try:
        yield url
    finally:
        reconfigure(**before)
        broker.stop(server)


def test_a_thousand_tasks_survive_a_worker_killed_at_random_points(embedded):
    import redis

    from webapp.celery import app

    client = redis.Redis.from_url(embedded)
    worker = Worker(
        concurrency=2, visibility_timeout=2.0, extra_env={"REDIS_URL": embedded}, queues=(QUEUE,)
    )
    kill_at = set(random.Random(13).sample(range(50, N), KILLS))
    try:
        worker.start()
        for i in range(N):
            app.send_task("celery.accumulate", args=(i,), task_id=f"cycle-{i}", queue=QUEUE)
            if i in kill_at:
                worker.kill()  # SIGKILL of the worker and its pool, messages in hand
                worker.start()
            assert worker.proc.poll() is None, worker.log()[-3000:]

        def stored() -> int:
            return sum(1 for _ in client.scan_iter("celery-task-meta-cycle-*", count=500))

        def inflight() -> int:
            return sum(client.llen(transport.inflight_key(c.decode())) for c in consumers())

        def consumers() -> list[bytes]:
            return client.hkeys(transport.REGISTRY_KEY)

        def settled() -> bool:
            # Nothing queued, taken or unacknowledged any more (a task's result is stored before
            # it is acknowledged), and the killed workers' consumers swept: the live one is left.
            idle = client.llen(QUEUE) == 0 and client.hlen("unacked") == 0 and inflight() == 0
            return idle and len(consumers()) == 1

        wait_for(settled, timeout=180, interval=0.5, what="every task to be consumed")
        alive = worker.proc.poll() is None
        log = worker.log()
    finally:
        worker.stop()
    ids = {
        k.decode().removeprefix("celery-task-meta-")
        for k in client.scan_iter("celery-task-meta-cycle-*")
    }
    lost = {f"cycle-{i}" for i in range(N)} - ids
    print(f"{N} tasks, {KILLS} kills: {len(lost)} lost ({sorted(lost)})")
    assert not lost
    assert alive and "Unrecoverable error" not in log
    assert log.count("==== start") == KILLS + 1
