"""The channel stores of live sessions (Redis and files) keep the same rules: a step is claimed
once, a timeout is final, a wrong token or an out-of-order step changes nothing."""

from __future__ import annotations

import json
import random
import threading

import pytest

from assessment.loop import live
from tests.webapp.harness import REDIS_URL
from webapp.live import store as livestore

TOKEN = "secret-token"


@pytest.fixture()
def store():
    import redis

    s = livestore.RedisStore(redis.Redis.from_url(REDIS_URL))
    sid = random.randrange(10**8, 10**9)  # a key space no other test uses
    s.prepare(sid, 1, TOKEN, clear=True)
    yield s, sid
    s.discard(sid)


def info(**kw) -> live.SessionInfo:
    base = dict(
        scenario=0,
        n_steps=10,
        h=1.0,
        t0=0.0,
        u_min=0.0,
        u_max=100.0,
        action="direct",
        step_timeout=5.0,
        connect_timeout=5.0,
        pacing=None,
        start={"r": 1.0, "y": 1.0, "u": 0.0},
    )
    return live.SessionInfo(**{**base, **kw})


def obs(k: int) -> live.Observation:
    return live.Observation(step=k, t=float(k), y=1.0 + k, r=2.0, z={}, u_prev=0.0)


def test_a_queued_session_takes_no_u_and_a_wrong_token_none_at_all(store):
    s, sid = store
    assert s.submit(sid, TOKEN, 0, 1.0).code == "state"
    channel = livestore.StoreChannel(s, sid, 1)
    channel.begin(info())
    channel.publish(obs(0), [])
    assert s.submit(sid, "other", 0, 1.0).code == "token"
    assert s.submit(sid + 1, TOKEN, 0, 1.0).code == "missing"
    refused = s.submit(sid, TOKEN, 3, 1.0)
    assert (refused.code, refused.expected) == ("step", 0)
    assert s.submit(sid, TOKEN, 0, 100.5).code == "range"
    assert s.submit(sid, TOKEN, 0, -1e-9).limits == (0.0, 100.0)
    # None of it reached the loop.
    assert channel.receive(0, 0.05).kind == "timeout"


def test_concurrent_answers_to_one_step_are_accepted_once(store):
    s, sid = store
    channel = livestore.StoreChannel(s, sid, 1)
    channel.begin(info())
    channel.publish(obs(0), [])
    verdicts = []
    threads = [
        threading.Thread(target=lambda u=u: verdicts.append(s.submit(sid, TOKEN, 0, u)))
        for u in (10.0, 20.0, 30.0, 40.0)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    accepted = [v for v in verdicts if v.code == "ok"]
    assert len(accepted) == 1 and len(verdicts) == 4
    answer = channel.receive(0, 1.0)
    assert answer.kind == "u" and answer.u in (10.0, 20.0, 30.0, 40.0)
    # The waiting call gets the next observation as its reply, and the trajectory grows.
    row = live.Row(step=0, t=0.0, y=1.0, r=2.0, z={}, u=answer.u)
    channel.publish(obs(1), [row])
    reply = json.loads(s.wait_reply(sid, 1, 0, 1.0))
    assert (reply["step"], reply["state"], reply["y"]) == (1, "running", 2.0)
    assert s.rows(sid) == [[0, 0.0, 1.0, 2.0, answer.u, {}]]
    assert s.submit(sid, TOKEN, 0, 5.0).code == "step"  # repeated: refused


def test_a_timeout_is_final_and_the_end_answers_a_pending_call(store):
    s, sid = store
    channel = livestore.StoreChannel(s, sid, 1)
    channel.begin(info())
    channel.publish(obs(0), [])
    assert channel.receive(0, 0.05).kind == "timeout"
    late = s.submit(sid, TOKEN, 0, 1.0)
    assert (late.code, late.state) == ("state", "timed_out")

    # A run that ends after an accepted u answers that call with how it ended.
    s.prepare(sid, 2, TOKEN, clear=True)
    channel = livestore.StoreChannel(s, sid, 2)
    channel.begin(info())
    channel.publish(obs(0), [])
    assert s.submit(sid, TOKEN, 0, 3.0).code == "ok"
    assert channel.receive(0, 1.0).u == 3.0
    outcome = live.LiveOutcome(
        state="failed", step=1, error={"code": "x", "message": "m"}, tested={}
    )
    channel.end(outcome, [live.Row(0, 0.0, 1.0, 2.0, {}, 3.0)])
    reply = json.loads(s.wait_reply(sid, 2, 0, 1.0))
    assert (reply["state"], reply["error"]["code"]) == ("failed", "x")
    assert not s.alive(sid)


def test_a_stale_attempt_cannot_write_and_a_stop_reaches_the_loop(store):
    s, sid = store
    old = livestore.StoreChannel(s, sid, 1)
    old.begin(info())
    s.prepare(sid, 2, TOKEN, clear=True)  # resumed elsewhere
    with pytest.raises(live.LiveError) as err:
        old.publish(obs(0), [])
    assert err.value.code == live.CHANNEL_LOST
    new = livestore.StoreChannel(s, sid, 2)
    new.begin(info())
    new.publish(obs(0), [])
    assert s.alive(sid)
    assert s.control(sid, "stop", token="wrong") == "token"
    assert s.control(sid, "stop", token=TOKEN, message="bye") == "ok"
    answer = new.receive(0, 1.0)
    assert (answer.kind, answer.message) == ("stop", "bye")
    assert s.submit(sid, TOKEN, 0, 1.0).code == "step"  # nothing more after a stop


def test_two_deployments_on_one_redis_keep_their_sessions_apart(settings):
    """Session ids are row ids of each deployment's own database: under its own prefix, one
    deployment's session 5 ending leaves the other's session 5 running."""
    import redis

    s = livestore.RedisStore(redis.Redis.from_url(REDIS_URL))
    sid = random.randrange(10**8, 10**9)
    prefixes = [f"{settings.REDIS_KEY_PREFIX}-{name}" for name in ("north", "south")]
    for prefix in prefixes:
        settings.REDIS_KEY_PREFIX = prefix
        s.prepare(sid, 1, TOKEN, clear=True)
        livestore.StoreChannel(s, sid, 1).begin(info())
    try:
        settings.REDIS_KEY_PREFIX = prefixes[0]
        assert s.end(sid, 1, live.DONE, "", "null", None, [])
        assert not s.alive(sid) and s.snapshot(sid)["state"] == live.DONE
        settings.REDIS_KEY_PREFIX = prefixes[1]
        assert s.alive(sid) and s.snapshot(sid)["state"] == live.QUEUED
    finally:
        for prefix in prefixes:
            settings.REDIS_KEY_PREFIX = prefix
            s.discard(sid)
