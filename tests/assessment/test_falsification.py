"""The falsification search on real runs of the FOPDT FMU: a set that breaks nothing has it
spend its budget, report the worst point of each constraint and find the largest overshoot a
brute-force grid finds; a set that breaks a limit ends it at the end of that generation."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from assessment.advice import checks, falsification, holdout
from assessment.config.loading import load_config

X = (30.0, 60.0, 0.0)  # a brisk PI: it saturates on large steps, so overshoot varies


@pytest.fixture
def cfg(fopdt_config):
    fopdt_config["suggestion"] = {
        "holdout": {"time_factor": 1.0},
        "falsification": {"evaluations": 60, "seed": 3},
    }
    return load_config(fopdt_config)


@pytest.fixture
def loose(cfg):
    """``cfg`` with limits that X meets everywhere: the search spends its budget."""
    data = cfg.to_dict()
    data["suggestion"]["constraints"] = {
        "max_overshoot": 1e6,
        "max_reversals_per_hour": 1e6,
        "oscillation": {"amplitude": 1000.0},
    }
    return load_config(data)


def test_the_search_spends_its_budget_and_its_worst_points_reproduce(loose):
    found = falsification.falsify(loose, X)
    assert found["evaluations"] == 60 and found["budget"] == 60
    names = [w["constraint"] for w in found["worst"]]
    assert set(names) == {"overshoot", "reversals_per_hour", "oscillation"}
    text = holdout.config_texts(loose)["setpoint"]
    worst = found["worst"][names.index("overshoot")]
    (row,) = checks.evaluate_point(text, json.dumps(worst["parameters"], sort_keys=True), [X])
    assert row["overshoot"] == pytest.approx(worst["value"], rel=1e-12)
    assert worst["limit"] == 1e6 and found["violations"] == []


def test_a_generation_that_breaks_a_limit_ends_the_search(cfg):
    found = falsification.falsify(cfg, X)
    # 3 dimensions: generations of 15 runs; X overshoots above 10 % within the first three
    assert found["violations"] and found["evaluations"] in (15, 30, 45)
    violation = found["violations"][0]
    text = holdout.config_texts(cfg)["setpoint"]
    point = json.dumps(violation["parameters"], sort_keys=True)
    (row,) = checks.evaluate_point(text, point, [X])
    assert checks.violations(row, checks.Constraints.of(cfg))


@pytest.mark.slow
def test_it_finds_the_largest_overshoot_of_a_brute_force_grid(loose):
    cfg = loose
    text = holdout.config_texts(cfg)["setpoint"]
    # setpoint.initial, setpoint.final in 292..296 K, d.value in -2..2
    grid = itertools.product(np.linspace(292, 296, 5), np.linspace(292, 296, 9), (-2.0, 0.0, 2.0))
    best = 0.0
    for a, b, d in grid:
        point = {"setpoint.initial": a, "setpoint.final": b, "d.value": d}
        (row,) = checks.evaluate_point(text, json.dumps(point, sort_keys=True), [X])
        if row.get("overshoot") is not None and row["overshoot_abs"] >= 0.1:
            best = max(best, row["overshoot"])
    found = falsification.falsify(cfg, X)
    worst = next(w for w in found["worst"] if w["constraint"] == "overshoot")
    assert best > 10.0  # a large overshoot somewhere: the search must find it
    assert worst["value"] >= 0.97 * best


def test_a_zero_budget_searches_nothing(cfg):
    data = cfg.to_dict()
    data["suggestion"]["falsification"] = {"evaluations": 0}
    found = falsification.falsify(load_config(data), X)
    assert found["evaluations"] == 0 and found["worst"] == []
