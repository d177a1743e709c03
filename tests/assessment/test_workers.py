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
