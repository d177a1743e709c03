"""Where a summary stands (``assessment.advice.progress``), kept in the cache for the pages.

The summary task wraps its map in a TrackedMap whose reports land here, at most every
``EVERY_S``; ``Assessment.progress`` reads them while the assessment is summarizing, so the
page says "suggestion: holdout 23 of 50" and its time estimate counts the stage's runs.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from django.core.cache import cache

from assessment.advice.progress import Progress, TrackedMap

#: Seconds between two writes of the same stage.
EVERY_S = 0.5

#: Seconds a report lives in the cache.
TTL_S = 6 * 3600


def key(assessment_id: int, token: str) -> str:
    return f"loopcheck:summary-progress:{assessment_id}:{token}"


def tracked(map_fn: Callable, assessment_id: int, token: str) -> TrackedMap:
    """``map_fn`` reporting into the cache entry of this run."""
    last = {"stage": None, "t": 0.0}

    def report(p: Progress) -> None:
        now = time.monotonic()
        if p.stage == last["stage"] and now - last["t"] < EVERY_S and p.done != p.total:
            return
        last.update(stage=p.stage, t=now)
        cache.set(key(assessment_id, token), p.to_dict(), timeout=TTL_S)

    return TrackedMap(map_fn, report)


def read(assessment_id: int, token: str) -> dict | None:
    """The last report of this run's summary, or None."""
    return cache.get(key(assessment_id, token))
