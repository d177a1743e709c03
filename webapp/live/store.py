"""Where the web processes and the worker running a live session meet: one key space per session.

One store, in every mode (the embedded default runs a Redis too):

- :class:`RedisStore`: a hash ``loopcheck:live:<id>`` (the session's current
  state and observation), per attempt a list of messages to the loop (``...:a<n>:u``: the
  controller's u, a stop, a cancel) and one reply list per answered step
  (``...:a<n>:reply:<k>``: the observation that follows, or how the session ended), the
  trajectory list (``...:traj``) and a lease the loop refreshes while it is alive. Every check
  and change that must not interleave is one Lua script, so a step is claimed exactly once and
  a timeout is final (BOPTEST-Service uses the same pattern).

Tokens are kept as their SHA-256 in the store. The engine side is :class:`StoreChannel`, an
``assessment.loop.live.Channel``; the API views call the web side (``submit``, ``wait_reply``,
``snapshot``, ``control``, ``rows``).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import redis
from django.conf import settings

from assessment.loop import live

#: Seconds the lease of a running loop lasts, as every task's lease (LOOPCHECK_LEASE_S): the
#: loop renews it at every step and while it waits, the worker process that supervises the
#: loop every few seconds (``flow.run_session``), so it lapses only when both are gone.
LEASE_S = max(1, math.ceil(settings.LEASE_S))  # whole seconds: Redis's EX takes no fraction
#: Seconds the keys of an ended session are kept in the store (the database keeps the rest).
KEEP_S = 24 * 3600
#: Longest single wait of the loop, so that it renews its lease and notices a restart.
CHUNK_S = min(2.0, LEASE_S / 3)
ACCEPTING = (live.WAITING, live.RUNNING)


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


@dataclass(frozen=True)
class Verdict:
    """The store's answer to a submitted u: code "ok" (claimed; ``attempt`` is set),
    "missing" (the store does not know the session), "token" (wrong token), "state" (the
    session takes no u in ``state``), "step" (``expected`` is the step awaiting u, -1 while the
    answer to the last one is being computed) or "range" (outside ``limits``)."""

    code: str
    attempt: int | None = None
    state: str | None = None
    expected: int | None = None
    limits: tuple[float, float] | None = None


class LiveStore:
    """Operations both stores provide (see the module docstring)."""

    def prepare(self, sid: int, attempt: int, token: str, *, clear: bool) -> None:
        """Make ``attempt`` the session's current one, state queued; ``clear`` empties the
        trajectory (a restart) instead of keeping it (a resume)."""
        raise NotImplementedError

    def snapshot(self, sid: int) -> dict | None:
        """The session's fields: attempt, token (hash), state, step, obs (JSON text), info
        (JSON text), error (JSON text), n_rows; None when the store does not know it."""
        raise NotImplementedError

    def peek(self, sid: int) -> dict | None:
        """The fields a controller's call needs (token, state, obs, error), cheaply."""
        return self.snapshot(sid)

    def submit(self, sid: int, token: str, step: int, u: float) -> Verdict:
        raise NotImplementedError

    def wait_reply(self, sid: int, attempt: int, step: int, timeout: float) -> bytes | None:
        """The reply (JSON bytes) to the u of ``step``, or None after ``timeout`` seconds."""
        raise NotImplementedError

    def control(self, sid: int, kind: str, *, token: str | None = None, message: str = "") -> str:
        """Send "stop" (the controller, with its token) or "cancel" (the user) to the loop.
        Returns "ok", "missing", "token" or the state that takes no message."""
        raise NotImplementedError

    def rows(self, sid: int, start: int = 0) -> list[list]:
        """Finished exchanges [step, t, y, r, u, z] from index ``start``."""
        raise NotImplementedError

    def alive(self, sid: int) -> bool:
        """Whether a loop holds the session's lease."""
        raise NotImplementedError

    def renew(self, sid: int, attempt: int, *, create: bool = False) -> None:
        """Renew the lease of the session's loop for LEASE_S; ``create``: also when there is
        none (the loop starts), else only while it exists (an ended loop's stays gone)."""
        raise NotImplementedError

    def hold_references(self, assessment_id: int) -> None:
        """The lease of a task optimising references of the assessment, for LEASE_S (it
        lapses by itself: tasks of several batches may hold it at once)."""
        raise NotImplementedError

    def references_held(self, assessment_id: int) -> bool:
        """Whether a task optimising references of the assessment is alive."""
        raise NotImplementedError

    def discard(self, sid: int) -> None:
        raise NotImplementedError

    # the loop's side
    def begin(self, sid: int, attempt: int, info: str, u_min: float, u_max: float) -> bool:
        raise NotImplementedError

    def poll(self, sid: int, attempt: int) -> live.Answer | None:
        """A stop or cancel sent to ``attempt`` (None when there is none), without waiting;
        renews the loop's lease. For a loop whose controller answers elsewhere (BACnet)."""
        raise NotImplementedError

    def claim(self, key: str, owner: str, ttl: float) -> bool:
        """Hold the named resource (a BACnet device's UDP endpoint) for ``owner`` for ``ttl``
        seconds: True when it was free or already ``owner``'s (then renewed)."""
        raise NotImplementedError

    def release(self, key: str, owner: str) -> None:
        """Free the resource if ``owner`` holds it."""
        raise NotImplementedError

    def publish(
        self,
        sid: int,
        attempt: int,
        step: int,
        obs: str,
        state: str,
        reply_to: int | None,
        rows: Sequence[str],
    ) -> bool:
        raise NotImplementedError

    def receive(self, sid: int, attempt: int, step: int, timeout: float) -> live.Answer:
        raise NotImplementedError

    def end(
        self,
        sid: int,
        attempt: int,
        state: str,
        message: str,
        error: str,
        reply_to: int | None,
        rows: Sequence[str],
    ) -> bool:
        raise NotImplementedError

    def abandon(self, sid: int, attempt: int, error: dict) -> bool:
        """End ``attempt`` as failed with ``error`` for a loop that cannot (its process died):
        a controller waiting for the reply to its step gets this end. False when ``attempt``
        is no longer the session's current one."""
        fields = self.snapshot(sid) or {}
        obs = json.loads(fields.get("obs") or "null") or {}
        info = json.loads(fields.get("info") or "null") or {}
        body = {
            "session": sid,
            "attempt": attempt,
            "scenario": info.get("scenario"),
            "n_steps": info.get("n_steps"),
            "state": live.FAILED,
            "step": int(fields.get("n_rows") or 0),
            "error": error,
            "kpis": None,
        }
        reply_to = obs.get("step") if isinstance(obs.get("step"), int) else None
        return self.end(
            sid, attempt, live.FAILED, json.dumps(body), json.dumps(error), reply_to, []
        )


def _answer(message: str | bytes) -> live.Answer:
    text = message.decode() if isinstance(message, bytes) else message
    kind, _, rest = text.partition(" ")
    if kind == "u":
        return live.Answer("u", u=float(rest.split(" ", 1)[1]))
    if kind in ("stop", "cancel"):
        return live.Answer(kind, message=rest)
    return live.Answer("lost", message=f"unknown message {text[:40]!r}")


# --------------------------------------------------------------------------- Redis

_SUBMIT = """
local v = redis.call('HMGET', KEYS[1], 'token', 'state', 'step', 'umin', 'umax', 'attempt')
if not v[6] then return {'missing'} end
if v[1] ~= ARGV[1] then return {'token'} end
if v[2] ~= 'waiting' and v[2] ~= 'running' then return {'state', v[2]} end
if v[3] ~= ARGV[2] then return {'step', v[2], v[3] or '-1'} end
local u = tonumber(ARGV[3])
if (v[4] and u < tonumber(v[4])) or (v[5] and u > tonumber(v[5])) then
  return {'range', v[2], v[4], v[5]}
end
redis.call('HSET', KEYS[1], 'step', '-1', 'state', 'running')
redis.call('RPUSH', KEYS[2] .. ':a' .. v[6] .. ':u', 'u ' .. ARGV[2] .. ' ' .. ARGV[3])
return {'ok', v[6]}
"""

_CONTROL = """
local v = redis.call('HMGET', KEYS[1], 'token', 'state', 'attempt')
if not v[3] then return 'missing' end
if ARGV[1] ~= '' and v[1] ~= ARGV[1] then return 'token' end
if ARGV[2] == 'cancel' and v[2] == 'queued' then
  redis.call('HSET', KEYS[1], 'state', 'cancelled', 'step', '-1')
  return 'ok'
end
if v[2] ~= 'waiting' and v[2] ~= 'running' then return v[2] end
redis.call('RPUSH', KEYS[2] .. ':a' .. v[3] .. ':u', ARGV[2] .. ' ' .. ARGV[3])
redis.call('HSET', KEYS[1], 'step', '-1')
return 'ok'
"""

_BEGIN = """
if redis.call('HGET', KEYS[1], 'attempt') ~= ARGV[1] then return 0 end
if redis.call('HGET', KEYS[1], 'state') == 'cancelled' then return 0 end
redis.call('DEL', KEYS[2] .. ':traj')
redis.call('HSET', KEYS[1], 'info', ARGV[2], 'umin', ARGV[3], 'umax', ARGV[4], 'step', '-1')
redis.call('SET', KEYS[2] .. ':lease', ARGV[1], 'EX', ARGV[5])
return 1
"""

_PUBLISH = """
if redis.call('HGET', KEYS[1], 'attempt') ~= ARGV[1] then return 0 end
if #ARGV > 6 then redis.call('RPUSH', KEYS[2] .. ':traj', unpack(ARGV, 7, #ARGV)) end
redis.call('HSET', KEYS[1], 'step', ARGV[2], 'obs', ARGV[3], 'state', ARGV[4])
if ARGV[5] ~= '' then
  local rk = KEYS[2] .. ':a' .. ARGV[1] .. ':reply:' .. ARGV[5]
  redis.call('RPUSH', rk, ARGV[3])
  redis.call('EXPIRE', rk, 300)
end
redis.call('SET', KEYS[2] .. ':lease', ARGV[1], 'EX', ARGV[6])
return 1
"""

_EXPIRE_STEP = """
if redis.call('HGET', KEYS[1], 'attempt') ~= ARGV[1] then return {'stale'} end
local m = redis.call('LPOP', KEYS[2] .. ':a' .. ARGV[1] .. ':u')
if m then return {'msg', m} end
redis.call('HSET', KEYS[1], 'step', '-1', 'state', 'timed_out')
return {'timeout'}
"""

_END = """
if redis.call('HGET', KEYS[1], 'attempt') ~= ARGV[1] then return 0 end
if #ARGV > 6 then redis.call('RPUSH', KEYS[2] .. ':traj', unpack(ARGV, 7, #ARGV)) end
redis.call('HSET', KEYS[1], 'state', ARGV[2], 'step', '-1', 'obs', ARGV[3], 'error', ARGV[4])
if ARGV[5] ~= '' then
  local rk = KEYS[2] .. ':a' .. ARGV[1] .. ':reply:' .. ARGV[5]
  redis.call('RPUSH', rk, ARGV[3])
  redis.call('EXPIRE', rk, 300)
end
redis.call('DEL', KEYS[2] .. ':lease', KEYS[2] .. ':a' .. ARGV[1] .. ':u')
redis.call('EXPIRE', KEYS[1], ARGV[6])
redis.call('EXPIRE', KEYS[2] .. ':traj', ARGV[6])
return 1
"""

_CLAIM = """
local v = redis.call('GET', KEYS[1])
if v and v ~= ARGV[1] then return 0 end
redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[2])
return 1
"""

_RELEASE = """
if redis.call('GET', KEYS[1]) == ARGV[1] then redis.call('DEL', KEYS[1]) end
return 1
"""

#: Rows sent in one script call at most (Lua's unpack has a stack limit).
_ROWS_PER_CALL = 500


class RedisStore(LiveStore):
    """The store on Redis; ``client`` is a redis.Redis (one connection pool per process)."""

    def __init__(self, client):
        self.r = client
        self._submit = client.register_script(_SUBMIT)
        self._control = client.register_script(_CONTROL)
        self._begin = client.register_script(_BEGIN)
        self._publish = client.register_script(_PUBLISH)
        self._expire = client.register_script(_EXPIRE_STEP)
        self._end = client.register_script(_END)
        self._claim = client.register_script(_CLAIM)
        self._release = client.register_script(_RELEASE)

    @staticmethod
    def _keys(sid: int) -> list[str]:
        p = f"{settings.REDIS_KEY_PREFIX}:live:{sid}"
        return [p, p]

    def prepare(self, sid, attempt, token, *, clear):
        h, p = self._keys(sid)
        pipe = self.r.pipeline()
        pipe.delete(h, f"{p}:lease")
        if clear:
            pipe.delete(f"{p}:traj")
        pipe.hset(h, mapping={"attempt": attempt, "token": token_hash(token), "state": live.QUEUED})
        pipe.hset(h, "step", -1)
        pipe.persist(f"{p}:traj")
        pipe.execute()

    def snapshot(self, sid):
        h, p = self._keys(sid)
        pipe = self.r.pipeline(transaction=False)
        pipe.hgetall(h)
        pipe.llen(f"{p}:traj")
        fields, n_rows = pipe.execute()
        if not fields:
            return None
        out = {k.decode(): v.decode() for k, v in fields.items()}
        out["n_rows"] = n_rows
        return out

    def peek(self, sid):
        h, _ = self._keys(sid)
        values = self.r.hmget(h, "token", "state", "obs", "error", "attempt")
        if values[4] is None:
            return None
        names = ("token", "state", "obs", "error", "attempt")
        return {k: v.decode() for k, v in zip(names, values, strict=True) if v is not None}

    def submit(self, sid, token, step, u):
        res = self._submit(keys=self._keys(sid), args=[token_hash(token), str(step), repr(u)])
        res = [x.decode() if isinstance(x, bytes) else x for x in res]
        return _verdict(res)

    def wait_reply(self, sid, attempt, step, timeout):
        _, p = self._keys(sid)
        got = self.r.blpop([f"{p}:a{attempt}:reply:{step}"], timeout=max(timeout, 0.01))
        return None if got is None else got[1]

    def control(self, sid, kind, *, token=None, message=""):
        res = self._control(
            keys=self._keys(sid), args=[token_hash(token) if token else "", kind, message]
        )
        return res.decode() if isinstance(res, bytes) else str(res)

    def rows(self, sid, start=0):
        _, p = self._keys(sid)
        return [json.loads(x) for x in self.r.lrange(f"{p}:traj", start, -1)]

    def alive(self, sid):
        _, p = self._keys(sid)
        return bool(self.r.exists(f"{p}:lease"))

    def renew(self, sid, attempt, *, create=False):
        _, p = self._keys(sid)
        self.r.set(f"{p}:lease", attempt, ex=LEASE_S, xx=not create)

    @staticmethod
    def _references_key(assessment_id: int) -> str:
        return f"{settings.REDIS_KEY_PREFIX}:live:references:{assessment_id}"

    def hold_references(self, assessment_id):
        self.r.set(self._references_key(assessment_id), 1, ex=LEASE_S)

    def references_held(self, assessment_id):
        return bool(self.r.exists(self._references_key(assessment_id)))

    def discard(self, sid):
        h, p = self._keys(sid)
        names = [h, f"{p}:traj", f"{p}:lease"]
        names += list(self.r.scan_iter(match=f"{p}:a*", count=1000))
        self.r.delete(*names)

    def begin(self, sid, attempt, info, u_min, u_max):
        return bool(
            self._begin(
                keys=self._keys(sid), args=[attempt, info, repr(u_min), repr(u_max), LEASE_S]
            )
        )

    def _push_rows(self, sid: int, rows: Sequence[str]) -> Sequence[str]:
        # Bulk rows (a resume's replay) go first, in parts; the script takes the last part.
        _, p = self._keys(sid)
        while len(rows) > _ROWS_PER_CALL:
            self.r.rpush(f"{p}:traj", *rows[:_ROWS_PER_CALL])
            rows = rows[_ROWS_PER_CALL:]
        return rows

    def publish(self, sid, attempt, step, obs, state, reply_to, rows):
        rows = self._push_rows(sid, rows)
        args = [attempt, step, obs, state, "" if reply_to is None else reply_to, LEASE_S, *rows]
        return bool(self._publish(keys=self._keys(sid), args=args))

    def receive(self, sid, attempt, step, timeout):
        _, p = self._keys(sid)
        key = f"{p}:a{attempt}:u"
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                res = self._expire(keys=self._keys(sid), args=[attempt])
                kind = res[0].decode() if isinstance(res[0], bytes) else res[0]
                if kind == "msg":
                    return _answer(res[1])
                if kind == "stale":
                    return live.Answer("lost", message="the session was restarted elsewhere")
                return live.Answer("timeout")
            got = self.r.blpop([key], timeout=min(left, CHUNK_S))
            if got is not None:
                return _answer(got[1])
            from assessment.loop import sandbox  # in the sandbox's child, which has it loaded

            sandbox.beat()  # waiting for the controller is progress, not a hung FMU
            # A long wait: renew the lease and make sure this attempt is still the current one.
            pipe = self.r.pipeline(transaction=False)
            pipe.hget(self._keys(sid)[0], "attempt")
            pipe.set(f"{p}:lease", attempt, ex=LEASE_S)
            current, _ = pipe.execute()
            if current is None or int(current) != attempt:
                return live.Answer("lost", message="the session was restarted elsewhere")

    def poll(self, sid, attempt):
        _, p = self._keys(sid)
        pipe = self.r.pipeline(transaction=False)
        pipe.hget(self._keys(sid)[0], "attempt")
        pipe.lpop(f"{p}:a{attempt}:u")
        pipe.set(f"{p}:lease", attempt, ex=LEASE_S)
        current, message, _ = pipe.execute()
        if current is None or int(current) != attempt:
            return live.Answer("lost", message="the session was restarted elsewhere")
        if message is None:
            return None
        answer = _answer(message)
        return answer if answer.kind in ("stop", "cancel") else None  # no u over HTTP here

    def claim(self, key, owner, ttl):
        return bool(
            self._claim(
                keys=[f"{settings.REDIS_KEY_PREFIX}:claim:{key}"], args=[owner, int(ttl * 1000)]
            )
        )

    def release(self, key, owner):
        self._release(keys=[f"{settings.REDIS_KEY_PREFIX}:claim:{key}"], args=[owner])

    def end(self, sid, attempt, state, message, error, reply_to, rows):
        rows = self._push_rows(sid, rows)
        args = [attempt, state, message, error, "" if reply_to is None else reply_to, KEEP_S]
        return bool(self._end(keys=self._keys(sid), args=[*args, *rows]))


def _verdict(res: list) -> Verdict:
    code = res[0]
    if code == "ok":
        return Verdict("ok", attempt=int(res[1]))
    if code == "state":
        return Verdict("state", state=res[1])
    if code == "step":
        return Verdict("step", state=res[1], expected=int(res[2]))
    if code == "range":
        return Verdict("range", state=res[1], limits=(float(res[2]), float(res[3])))
    return Verdict(code)


# --------------------------------------------------------------------------- the loop's channel


class StoreChannel:
    """``assessment.loop.live.Channel`` over a store, for session ``sid`` attempt ``attempt``.

    Builds the JSON the API answers with once per step, so the web side passes it on as it is.
    """

    def __init__(self, store: LiveStore, sid: int, attempt: int):
        self.store, self.sid, self.attempt = store, int(sid), int(attempt)
        self.info: live.SessionInfo | None = None
        self._answered: int | None = None  # the step whose u came and awaits its reply
        self._running = False  # a controller answering elsewhere (BACnet) has answered
        self._head: dict = {}

    def _lost(self) -> live.LiveError:
        return live.LiveError(
            "the session was resumed, restarted or cancelled elsewhere", code=live.CHANNEL_LOST
        )

    def begin(self, info: live.SessionInfo) -> None:
        self.info = info
        self._head = {
            "session": self.sid,
            "attempt": self.attempt,
            "scenario": info.scenario,
            "n_steps": info.n_steps,
        }
        if not self.store.begin(
            self.sid, self.attempt, json.dumps(info.to_dict()), info.u_min, info.u_max
        ):
            raise self._lost()

    def answered_elsewhere(self) -> None:
        """The controller answered a step other than over this store (BACnet): the session
        shows running from its next step on, and no reply is kept for an HTTP caller."""
        self._running = True

    def publish(self, observation: live.Observation, completed: Sequence[live.Row]) -> None:
        ran = self._answered is not None or self._running
        state = live.RUNNING if ran else live.WAITING
        body = {**self._head, "state": state, **observation.to_dict()}
        body["deadline_s"] = (
            self.info.connect_timeout if state == live.WAITING else self.info.step_timeout
        )
        ok = self.store.publish(
            self.sid,
            self.attempt,
            observation.step,
            json.dumps(body),
            state,
            self._answered,
            [json.dumps(r.to_list()) for r in completed],
        )
        if not ok:
            raise self._lost()
        self._answered = None

    def receive(self, step: int, timeout: float) -> live.Answer:
        answer = self.store.receive(self.sid, self.attempt, step, timeout)
        if answer.kind == "u":
            self._answered = step
        return answer

    def end(self, outcome: live.LiveOutcome, completed: Sequence[live.Row]) -> None:
        body = {
            **self._head,
            "state": outcome.state,
            "step": outcome.step,
            "error": outcome.error,
            "kpis": (outcome.tested.get("tested") or {}).get("kpis"),
        }
        self.store.end(
            self.sid,
            self.attempt,
            outcome.state,
            json.dumps(body),
            json.dumps(outcome.error),
            self._answered,
            [json.dumps(r.to_list()) for r in completed],
        )
        self._answered = None


# --------------------------------------------------------------------------- the store in use


@lru_cache(maxsize=4)
def store_for(where: str) -> LiveStore:
    """The store on the Redis at URL ``where`` (one per process and URL).

    No socket timeout on reads: a step call waits for its reply in a blocking pop of up to
    ``REPLY_MARGIN_S`` plus the pacing's delay, longer than redis-py's default of 5 s (which
    turned a slow step into an HTTP 500); Redis ends every pop at its own timeout."""
    client = redis.Redis.from_url(
        where,
        health_check_interval=30,
        socket_timeout=None,
        socket_connect_timeout=5,
    )
    return RedisStore(client)


def store() -> LiveStore:
    """The store of these settings: the Redis of REDIS_URL (the embedded one without it)."""
    return store_for(settings.REDIS_URL)
