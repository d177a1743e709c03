"""The summary's batches shared through the real Redis (webapp.assessments.fanout): the result
is the plain map's, whoever runs the chunks; helpers take chunks; a chunk a helper took and
left is run again by the coordinator."""

from __future__ import annotations

import math
import threading

import pytest
import redis

from assessment.advice.analysis import improvement
from tests.webapp.harness import REDIS_URL
from webapp.assessments import fanout


@pytest.fixture
def client():
    return redis.Redis.from_url(REDIS_URL)


BEFORE = [float(k + 1) for k in range(40)]
AFTER = [0.5 * k for k in range(40)]


def expected():
    return [improvement(a, b) for a, b in zip(BEFORE, AFTER, strict=True)]


def test_with_no_helper_free_the_coordinator_runs_every_chunk(client):
    sent = []
    fan = fanout.FanOut(client, map, sent.append, helpers=3)
    assert fan(improvement, BEFORE, AFTER) == expected()
    # 40 calls over (3 + 1) workers x 2 chunks: 8 chunks, 3 helper tasks sent, none ran
    assert len(sent) == 3 and fan.stats == {"batches": 1, "chunks": 8, "chunks_here": 8}


def test_helpers_share_the_chunks_and_the_result_is_the_same(client):
    ran = []

    def slow_map(fn, *columns):
        ran.append(threading.current_thread().name)
        return list(map(fn, *columns))

    def send(batch):
        t = threading.Thread(target=fanout.take, args=(client, batch, slow_map), name="helper")
        t.start()

    fan = fanout.FanOut(client, slow_map, send, helpers=2)
    assert fan(improvement, BEFORE, AFTER) == expected()
    assert fan.stats["chunks"] == 6 and ran.count("helper") + fan.stats["chunks_here"] == 6


def test_a_chunk_a_helper_took_and_left_is_run_again(client):
    def send(batch):
        client.lpop(fanout._keys(batch)["todo"])  # taken by a process that then died

    fan = fanout.FanOut(client, map, send, helpers=1, stale_s=0.2)
    assert fan(improvement, BEFORE, AFTER) == expected()
    assert fan.stats["chunks_here"] == 3  # of 4: one was lost and run again below


def test_only_engine_functions_travel_and_values_survive_json(client):
    with pytest.raises(ValueError, match="only the engine"):
        fanout.function_name(math.sqrt)
    fan = fanout.FanOut(client, map, lambda b: None, helpers=1)
    out = fan(improvement, [1.0, 0.0, 2.0], [math.inf, 0.0, 1.0])
    assert out[0] == -math.inf and out[1] == 0.0 and out[2] == 0.5
