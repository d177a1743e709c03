"""The summary's progress map: the same results as the map it wraps, chunked reports in a
stage with a chunk, one report a batch otherwise, and the stage's time counted apart."""

from __future__ import annotations

from assessment.advice import progress
from assessment.advice.progress import TrackedMap


def test_a_chunked_stage_reports_each_chunk_and_keeps_the_results_in_order():
    seen, calls = [], []

    def inner(fn, *columns):
        calls.append(len(columns[0]))
        return list(map(fn, *columns))

    tracked = TrackedMap(inner, lambda p: seen.append(p.text()))
    with progress.stage(tracked, "holdout", 50, chunk=16):
        out = tracked(pow, list(range(50)), [2] * 50)
    assert out == [k**2 for k in range(50)]
    assert calls == [16, 16, 16, 2]
    assert seen == [
        "suggestion: holdout 0 of 50",
        "suggestion: holdout 16 of 50",
        "suggestion: holdout 32 of 50",
        "suggestion: holdout 48 of 50",
        "suggestion: holdout 50 of 50",
    ]
    with progress.stage(tracked, "search"):
        tracked(pow, [3] * 13, [2] * 13)
    assert calls[-1] == 13 and seen[-1] == "suggestion: search, 13 runs"
    assert set(tracked.seconds) >= {"cross-check", "holdout", "search"}


def test_a_plain_map_ignores_stages():
    with progress.stage(map, "holdout", 3, chunk=1):
        assert list(map(abs, [-1, -2])) == [1, 2]


def test_the_first_stage_is_clocked_from_the_first_batch_not_from_the_maps_making(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: now[0])
    tracked = progress.TrackedMap(map, lambda p: None)
    now[0] = 160.0  # the command line's scenarios run before the summary's first batch

    def work(x):
        now[0] += 5.0
        return x

    assert tracked(work, [1, 2]) == [1, 2]
    tracked._clock()
    assert tracked.seconds == {"cross-check": 10.0} and tracked.now().elapsed_s == 10.0
