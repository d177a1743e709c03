"""The suite's broker cleanup (``harness.purge_queue``), run after every worker a test ends with
SIGKILL: on the real Redis, it drops what the test queues left (their messages, the deliveries
a killed worker held unacknowledged, the inflight lists of their consumers) and nothing of any
other queue, which other test processes and people share the server with."""

from __future__ import annotations

import uuid

import pytest
import redis
from kombu.transport.redis import Channel
from kombu.utils.json import dumps

from tests.webapp.harness import QUEUE, REDIS_URL, purge_queue
from webapp import transport

pytestmark = [pytest.mark.redis]


def _record(queue: str) -> str:
    return dumps([{"body": "e30=", "properties": {}}, queue, queue])


def test_purge_drops_the_test_queues_leftovers_and_keeps_the_others():
    client = redis.Redis.from_url(REDIS_URL)
    other = f"other-{uuid.uuid4().hex[:8]}"
    ours = {f"t-{uuid.uuid4().hex}": q for q in (QUEUE, f"{QUEUE}-live")}
    theirs = {f"t-{uuid.uuid4().hex}": other}
    consumers = {uuid.uuid4().hex: QUEUE, uuid.uuid4().hex: other}
    try:
        for tag, queue in {**ours, **theirs}.items():
            client.hset(Channel.unacked_key, tag, _record(queue))
            client.zadd(Channel.unacked_index_key, {tag: 1.0})
        for consumer, queue in consumers.items():
            client.hset(transport.REGISTRY_KEY, consumer, queue)
            client.lpush(transport.inflight_key(consumer), "{}")
            client.set(transport.heartbeat_key(consumer), 1, ex=60)
        client.lpush(QUEUE, "{}")
        client.lpush(other, "{}")

        purge_queue()

        assert not any(client.hexists(Channel.unacked_key, tag) for tag in ours)
        assert not any(client.zscore(Channel.unacked_index_key, tag) is not None for tag in ours)
        assert all(client.hexists(Channel.unacked_key, tag) for tag in theirs)
        assert all(client.zscore(Channel.unacked_index_key, tag) is not None for tag in theirs)
        kept = {c for c, q in consumers.items() if client.hexists(transport.REGISTRY_KEY, c)}
        assert kept == {c for c, q in consumers.items() if q == other}
        for consumer, queue in consumers.items():
            left = client.exists(
                transport.inflight_key(consumer), transport.heartbeat_key(consumer)
            )
            assert left == (2 if queue == other else 0)
        assert client.llen(QUEUE) == 0 and client.llen(other) == 1
    finally:
        for tag in {**ours, **theirs}:
            client.hdel(Channel.unacked_key, tag)
            client.zrem(Channel.unacked_index_key, tag)
        for consumer in consumers:
            client.hdel(transport.REGISTRY_KEY, consumer)
            client.delete(transport.inflight_key(consumer), transport.heartbeat_key(consumer))
        client.delete(other)
