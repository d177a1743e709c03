"""The CLI's worker processes: results in order, fair batches that stay with the process that
prepared a scenario, and errors and dead workers reported in the parent, which replaces them."""

import os
from collections import Counter

import pytest

from assessment.loop.sandbox import SandboxError
from assessment.workers import pool as workers_pool


def _whoami(tag: str, key: str) -> tuple[str, str, int]:
    return tag, key, os.getpid()


def _square(x: int, key: str = "") -> int:
    return x * x


def _fail(x: int, key: str) -> int:
    if x == 2:
        raise ValueError(f"no {x}")
    return x


def _die(x: int) -> int:
    os._exit(3)


def _die_at_two(x: int, key: str) -> int:
    if x == 2:
        os._exit(3)
    return x


def test_workers_map_like_map_and_send_a_scenario_to_the_process_that_ran_it():
    keys = ["a", "b", "c", "d", "e"]
    with workers_pool(2) as pool:
        assert sorted(pool.run_each(_square, [(i,) for i in range(7)], list("abcdefg"))) == [
            i * i for i in range(7)
        ]
        ran = {key: pid for _, key, pid in pool.run_each(_whoami, [("run", k) for k in keys], keys)}
        first = pool.map_by_key(_whoami, ["map"] * 5, keys)
        assert [(tag, key) for tag, key, _ in first] == [("map", k) for k in keys]  # in order
        loads = Counter(pid for *_, pid in first)
        assert sorted(loads.values()) == [2, 3]  # a fair share each
        # a scenario stays with the process that ran it unless that one has more than its share
        excess = max(0, max(Counter(ran.values()).values()) - 3)
        assert sum(1 for _, key, pid in first if pid != ran[key]) == excess
        assert pool.map_by_key(_whoami, ["map"] * 5, keys) == first  # and then sticks
        assert pool.map_by_key(_square, [], []) == []


def test_an_error_in_a_worker_is_raised_by_the_parent_and_a_dead_worker_is_one_error():
    with workers_pool(2) as pool:
        with pytest.raises(ValueError, match="no 2"):
            pool.map_by_key(_fail, [1, 2, 3, 4], ["k", "l", "m", "n"])
        assert pool.map_by_key(_square, [3, 4], ["k", "l"]) == [9, 16]  # still serving
        with pytest.raises(SandboxError, match="exited with code 3"):
            list(pool.run_each(_die, [(1,)], ["k"]))
        assert pool.map_by_key(_square, [5, 6], ["k", "l"]) == [25, 36]  # a fresh process


def test_a_dead_worker_is_a_failure_of_its_call_and_the_others_complete():
    def failed(call, error):
        return ("failed", error.code)

    with workers_pool(2) as pool:
        calls = [(1, "a"), (2, "b"), (3, "c"), (4, "d")]
        results = list(pool.run_each(_die_at_two, calls, list("abcd"), on_failure=failed))
    assert sorted(results, key=str) == sorted([1, ("failed", "fmu_crashed"), 3, 4], key=str)


def _wait_for_last(x: int, key: str, flag: str) -> tuple[int, int]:
    """Item 0 waits (at most 20 s) for the file that the last item writes."""
    import time
    from pathlib import Path

    if x == 0:
        until = time.monotonic() + 20
        while not Path(flag).exists() and time.monotonic() < until:
            time.sleep(0.01)
    if x == 5:
        Path(flag).write_text("done")
    return x, os.getpid()


def test_items_no_worker_owns_go_one_at_a_time_to_whichever_is_free(tmp_path):
    # Item 0 holds its worker until item 5 has run: handed out one at a time, items 1 to 5
    # all go to the other worker (in fair batches of three, item 0's worker would hold two of
    # them behind it).
    flag = str(tmp_path / "flag")
    keys = [f"point {i}" for i in range(6)]
    with workers_pool(2) as pool:
        got = pool.map_by_key(_wait_for_last, list(range(6)), keys, [flag] * 6)
        assert [x for x, _ in got] == list(range(6))  # in order
        slow = got[0][1]
        assert [pid for _, pid in got[1:]] == [got[1][1]] * 5 and got[1][1] != slow
        # they are owned from then on: within its fair share (3) a point stays with the
        # worker that prepared it, the rest move to the least loaded one
        fast = got[1][1]
        again = pool.map_by_key(_whoami, ["map"] * 6, keys)
        assert [pid for *_, pid in again] == [slow, fast, fast, fast, slow, slow]
