"""The workers' broker transport (webapp.transport) against the real Redis: a message taken by
a consumer is in its inflight list until it is recorded as unacknowledged, and the inflight list
of a consumer whose heartbeat is gone goes back to its queue, to be delivered next."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import uuid

import pytest
import redis
from kombu import Connection, Exchange, Queue
from kombu.transport import redis as kombu_redis

from tests.webapp.harness import REDIS_URL, ROOT
from webapp import transport

pytestmark = pytest.mark.redis

OPTIONS = {"priority_steps": [0], "visibility_timeout": 3600}


@pytest.fixture()
def client():
    client = redis.Redis.from_url(REDIS_URL)
    yield client
    client.close()


def consumer(client, queue: str, entries: list[bytes], *, alive: bool) -> str:
    """A consumer id registered for ``queue`` with ``entries`` in its inflight list (newest
    first, as BLMOVE ... LEFT leaves them), with a heartbeat if ``alive``."""
    name = uuid.uuid4().hex
    client.hset(transport.REGISTRY_KEY, name, queue)
    if entries:
        client.rpush(transport.inflight_key(name), *entries)
    if alive:
        client.set(transport.heartbeat_key(name), 1, ex=60)
    return name


def test_the_sweep_gives_back_what_a_dead_consumer_took_and_leaves_a_live_one_alone(client):
    queue = f"sweep-{uuid.uuid4().hex}"
    client.lpush(queue, b"waiting")
    dead = consumer(client, queue, [b"taken second", b"taken first"], alive=False)
    live = consumer(client, queue, [b"in hand"], alive=True)
    try:
        transport.sweep(client)
        # Consumers pop from the right: the dead consumer's messages come first, oldest first.
        assert [client.rpop(queue) for _ in range(4)] == [
            b"taken first",
            b"taken second",
            b"waiting",
            None,
        ]
        assert not client.exists(transport.inflight_key(dead))
        assert not client.hexists(transport.REGISTRY_KEY, dead)
        assert client.lrange(transport.inflight_key(live), 0, -1) == [b"in hand"]
        assert client.hget(transport.REGISTRY_KEY, live) == queue.encode()
        transport.sweep(client)  # a second sweep finds nothing more to move
        assert client.llen(queue) == 0
    finally:
        client.delete(queue, transport.inflight_key(live), transport.heartbeat_key(live))
        client.hdel(transport.REGISTRY_KEY, dead, live)


def test_a_message_taken_and_recorded_leaves_the_inflight_list_in_the_same_step(client):
    name = f"taken-{uuid.uuid4().hex}"
    queue = Queue(name, Exchange(name, type="direct"), routing_key=name)
    seen = []
    with Connection(REDIS_URL, transport=transport.Transport, transport_options=OPTIONS) as conn:
        conn.Producer().publish(
            {"n": 1}, exchange=queue.exchange, routing_key=name, declare=[queue]
        )

        def received(body, message):
            channel = message.channel
            inflight = transport.inflight_key(channel._consumer)
            unacked = client.hget(channel.unacked_key, message.delivery_tag)
            seen.append((body, client.llen(inflight), unacked is not None))
            message.ack()

        with conn.Consumer(queue, callbacks=[received]):
            conn.drain_events(timeout=10)
    assert seen == [({"n": 1}, 0, True)]  # taken by BLMOVE, recorded, out of the inflight list
    assert client.llen(name) == 0
    client.delete(name)


KILLED_BEFORE_RECORDING = """
import os, signal
from kombu import Connection, Exchange, Queue
from kombu.transport import redis as kombu_redis
from webapp import transport

def killed(self, message, delivery_tag):  # SIGKILL where kombu would record the message
    os.kill(os.getpid(), signal.SIGKILL)

transport.QoS.append = killed
name = {name!r}
queue = Queue(name, Exchange(name, type="direct"), routing_key=name)
with Connection({url!r}, transport=transport.Transport, transport_options={options!r}) as conn:
    with conn.Consumer(queue, callbacks=[lambda body, message: None]):
        conn.drain_events(timeout=10)
"""


def test_a_consumer_killed_between_taking_and_recording_a_message_loses_nothing(client):
    name = f"killed-{uuid.uuid4().hex}"
    queue = Queue(name, Exchange(name, type="direct"), routing_key=name)
    options = dict(OPTIONS, inflight_heartbeat_ttl=1)
    with Connection(REDIS_URL, transport=transport.Transport, transport_options=options) as conn:
        conn.Producer().publish(
            {"n": 7}, exchange=queue.exchange, routing_key=name, declare=[queue]
        )
        script = KILLED_BEFORE_RECORDING.format(name=name, url=REDIS_URL, options=options)
        done = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(script)], cwd=ROOT, timeout=60, check=False
        )
        assert done.returncode == -9
        assert client.llen(name) == 0  # taken from the queue, and not recorded
        (dead,) = [
            c.decode()
            for c, q in client.hgetall(transport.REGISTRY_KEY).items()
            if q.decode() == name
        ]
        assert client.lrange(transport.inflight_key(dead), 0, -1) != []  # in its inflight list
        got = []
        with conn.Consumer(
            queue, callbacks=[lambda body, message: (got.append(body), message.ack())]
        ):
            # The dead consumer's heartbeat runs out after 1 s; this consumer's sweeps (on every
            # empty poll) then give the message back and it is delivered here.
            for _ in range(10):
                try:
                    conn.drain_events(timeout=1)
                    break
                except TimeoutError:
                    continue
    assert got == [{"n": 7}]
    assert not client.exists(transport.inflight_key(dead))
    client.delete(name)


def test_workers_use_this_transport_for_the_embedded_socket_and_redis_urls_not_for_tls():
    def chosen(redis_url: str) -> type:
        conn = Connection(transport.url(redis_url), transport=transport.selected_for(redis_url))
        return conn.get_transport_cls()

    socket_url = "unix:///var/loopcheck/redis/redis.sock?db=3"
    assert (
        transport.url(socket_url)
        == "loopcheck+socket:///var/loopcheck/redis/redis.sock?virtual_host=3"
    )
    assert chosen(socket_url) is transport.Transport
    assert chosen("redis://10.0.0.5:6379/2") is transport.Transport
    assert chosen("rediss://10.0.0.5:6380/2") is kombu_redis.Transport
