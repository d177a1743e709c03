"""Replays of measured steps, run by a worker: the web process never loads FMU code.

A page or the API asks for the replay of step ``n`` of a loop with a controller (``ask``). The
first ask sends the task (``measured/tasks.py``: the replay in the worker's sandbox, under its
time limit) and answers "running"; each later ask of the same replay reads what the task stored
in the cache (Redis, shared by web and workers): "running", "done" with the result or
"failed" with the reason (a crash or a hang of the FMU, a bad input). A replay whose task went
silent past its time limit (its worker lost) is sent again on the next ask. Nothing is
stored in the database; a finished replay is kept for ``KEEP_S``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time

from django.conf import settings
from django.core.cache import cache

from webapp.celery import app
from webapp.measured.models import Trend

log = logging.getLogger("webapp.measured")

TASK = "webapp.measured.tasks.replay_measured_step"
#: A finished replay is answered from the cache for this long (s).
KEEP_S = 3600.0
#: The replay task's soft time limit (s): past it the replay fails with that reason.
LIMIT_S = settings.REPLAY_TIME_LIMIT_S
#: A replay still "running" this long after it was sent lost its worker: it is sent again.
LOST_AFTER_S = LIMIT_S + 60.0

RUNNING, DONE, FAILED = "running", "done", "failed"


def key_of(trend: Trend, loop: dict, controller: dict, n: int) -> str:
    """The cache key of a replay: the trend, its model version and mapping, the loop, the
    controller and the step; changing any of them is another replay."""
    model = trend.system_model
    what = [trend.pk, trend.created_at, trend.sha256, trend.mapping, model.pk, model.sha256]
    what += [model.parameters]
    what += [loop, controller, n]
    digest = hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()
    return f"replay:{trend.pk}:{digest[:32]}"


def ask(trend: Trend, loop: dict, controller: dict, n: int) -> dict:
    """The state of the replay: {"state": "running"} (sent now or earlier), {"state": "done",
    "result": ...} or {"state": "failed", "error": message}."""
    key = key_of(trend, loop, controller, n)
    entry = cache.get(key)
    if entry is not None and not _lost(entry):
        return entry
    fresh = {"state": RUNNING, "sent": time.time()}
    if entry is None:
        if not cache.add(key, fresh, KEEP_S):
            return cache.get(key) or fresh  # another request sent it meanwhile
    else:
        cache.set(key, fresh, KEEP_S)  # its worker was lost: send it again
    try:
        app.signature(TASK, args=(key, trend.pk, loop, controller, n)).apply_async()
    except Exception as exc:  # noqa: BLE001 - kombu's and redis's connection errors differ
        log.warning("could not queue the replay of trend %s", trend.pk, exc_info=True)
        cache.delete(key)
        return {
            "state": FAILED,
            "error": f"the task queue cannot be reached ({type(exc).__name__}); try again",
        }
    return fresh


def _lost(entry: dict) -> bool:
    return entry.get("state") == RUNNING and time.time() - entry.get("sent", 0) > LOST_AFTER_S


def store(key: str, *, result: dict | None = None, error: str | None = None) -> None:
    """What the worker's task found: the result, or the reason it failed."""
    if error is not None:
        cache.set(key, {"state": FAILED, "error": error}, KEEP_S)
    else:
        cache.set(key, {"state": DONE, "result": result}, KEEP_S)
