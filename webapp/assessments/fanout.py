"""The summary's batches over the Celery workers: shared through Redis, so no task waits idle.

``pipeline.summarize`` sends its re-simulations as batches through a map_fn. The summary task
(the coordinator) gets a :class:`FanOut` map: each batch is cut into chunks, stored in Redis
(the calls as JSON, a list of the chunks still to take), and one ``run_summary_chunk`` task is
sent per chunk beyond the first (at most ``helpers``). The coordinator then takes chunks off
the list itself and runs them in its own sandbox until none is left, and waits for the chunks
that helper tasks took. A helper task takes chunks until none is left. So a summary never
waits for a free worker: with none free, the coordinator runs every chunk itself, as one task
did before; with N free worker processes, N + 1 share the batch, on one host or many.

A chunk a helper took but whose result does not come within ``stale_s`` (the helper's process
was killed) is run again by the coordinator; the runs are deterministic and the first result
stored wins, so a chunk that runs twice changes nothing. The keys expire after ``TTL_S``.
Functions travel by name (``module:qualname``, only those of ``assessment``), arguments and
results as JSON.
"""

from __future__ import annotations

import importlib
import json
import math
import time
import uuid
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import Any

import redis
from django.conf import settings

#: Seconds the keys of a batch live in Redis.
TTL_S = 3600

#: Seconds between looks at the results while the coordinator waits for helpers.
POLL_S = 0.05

PREFIX = f"{settings.REDIS_KEY_PREFIX}:fanout"


@lru_cache(maxsize=1)
def client():
    """The Redis of the settings (REDIS_URL, or the embedded one), one per process."""
    return redis.Redis.from_url(settings.REDIS_URL, socket_connect_timeout=5)


def _keys(batch: str) -> dict[str, str]:
    base = f"{PREFIX}:{batch}"
    return {k: f"{base}:{k}" for k in ("todo", "calls", "done", "taken", "fn")}


def function_name(fn: Callable) -> str:
    """``module:qualname`` of an engine function (the only ones a batch may name)."""
    name = f"{fn.__module__}:{fn.__qualname__}"
    if not fn.__module__.startswith("assessment."):
        raise ValueError(f"only the engine's functions fan out, not {name}")
    return name


def resolve(name: str) -> Callable:
    module, _, qualname = name.partition(":")
    if not module.startswith("assessment."):
        raise ValueError(f"only the engine's functions fan out, not {name}")
    return getattr(importlib.import_module(module), qualname)


def _run_chunk(client, batch: str, chunk: int, run: Callable) -> None:
    """Run one chunk's calls through ``run`` (a map) and store its result once."""
    k = _keys(batch)
    fn = resolve(client.get(k["fn"]).decode())
    columns = json.loads(client.hget(k["calls"], chunk))
    result = list(run(fn, *columns))
    client.hsetnx(k["done"], chunk, json.dumps(result, default=_plain))
    client.expire(k["done"], TTL_S)


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as JSON takes them."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def take(client, batch: str, run: Callable) -> int:
    """Take and run chunks of ``batch`` until none is left; how many this call ran."""
    k = _keys(batch)
    n = 0
    while True:
        raw = client.lpop(k["todo"])
        if raw is None:
            return n
        chunk = int(raw)
        client.hset(k["taken"], chunk, time.time())
        _run_chunk(client, batch, chunk, run)
        n += 1


class FanOut:
    """A map_fn over the workers (module docstring). ``client``: a redis.Redis; ``run``: this
    process's own map (its sandbox's); ``send(batch)``: sends one helper task; ``helpers``: at
    most this many helper tasks a batch; ``chunks_per_worker``: chunks per expected worker."""

    def __init__(
        self,
        client,
        run: Callable,
        send: Callable[[str], None],
        *,
        helpers: int = 4,
        chunks_per_worker: int = 2,
        stale_s: float = 300.0,
    ):
        self.client, self.run, self.send = client, run, send
        self.helpers, self.per_worker, self.stale_s = helpers, chunks_per_worker, stale_s
        self.stats = {"batches": 0, "chunks": 0, "chunks_here": 0}

    def __call__(self, fn: Callable, *iterables: Sequence) -> list:
        columns = [list(it) for it in iterables]
        n = len(columns[0]) if columns else 0
        if n == 0:
            return []
        if self.helpers <= 0 or n == 1:
            return list(self.run(fn, *columns))
        size = math.ceil(n / min(n, (self.helpers + 1) * self.per_worker))
        parts = [[c[lo : lo + size] for c in columns] for lo in range(0, n, size)]
        batch = uuid.uuid4().hex
        self._store(batch, fn, parts)
        self._began = time.time()
        for _ in range(min(self.helpers, len(parts) - 1)):
            self.send(batch)
        here = take(self.client, batch, self.run)
        results = self._collect(batch, len(parts))
        self.stats["batches"] += 1
        self.stats["chunks"] += len(parts)
        self.stats["chunks_here"] += here
        self.client.delete(*_keys(batch).values())
        return [r for part in results for r in part]

    def _store(self, batch: str, fn: Callable, parts: list[list[list[Any]]]) -> None:
        k = _keys(batch)
        pipe = self.client.pipeline()
        pipe.set(k["fn"], function_name(fn), ex=TTL_S)
        pipe.hset(k["calls"], mapping={i: json.dumps(p) for i, p in enumerate(parts)})
        pipe.rpush(k["todo"], *range(len(parts)))
        for key in (k["calls"], k["todo"]):
            pipe.expire(key, TTL_S)
        pipe.execute()

    def _collect(self, batch: str, n: int) -> list[list]:
        """The results of the n chunks, running again any a helper took and left."""
        k = _keys(batch)
        while True:
            done = self.client.hgetall(k["done"])
            if len(done) >= n:
                return [json.loads(done[str(i).encode()]) for i in range(n)]
            taken = self.client.hgetall(k["taken"])
            now = time.time()
            for chunk in range(n):
                key = str(chunk).encode()
                if key in done:
                    continue
                # taken and silent, or popped by a process that died before saying so
                since = float(taken[key]) if key in taken else self._began
                if now - since > self.stale_s:
                    self.client.hset(k["taken"], chunk, now)
                    _run_chunk(self.client, batch, chunk, self.run)
            time.sleep(POLL_S)
