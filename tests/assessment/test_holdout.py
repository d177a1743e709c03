"""The holdout sample: what it varies, and its verdict on real runs of the FOPDT FMU."""

from __future__ import annotations

import copy
import dataclasses
import json

import pytest

from assessment import pipeline
from assessment.advice import checks, holdout
from assessment.config.loading import load_config
from assessment.errors import ConfigError
from assessment.loop.scenario import design_parameters


@pytest.fixture
def valve_cfg():
    return load_config(
        {
            "system": "reheater-valve-loop",
            "controller": {"type": "pid", "kp": 1.5, "ti": 850.0},
        },
        check_model=False,
    )


def test_the_held_inputs_become_sampled_disturbances_over_a_longer_window(valve_cfg):
    configs = holdout.holdout_configs(valve_cfg)
    data = configs["setpoint"]
    assert "T_air_in" not in data["system"]["inputs"] and "V_air" not in data["system"]["inputs"]
    extra = {d["variable"]: d for d in data["doe"]["disturbances"]}
    assert extra["T_air_in"]["value"] == {"min": 285.0, "max": 295.0}
    assert extra["V_air"]["value"]["min"] == pytest.approx(0.5 * 7500 / 3600)
    assert data["simulation"]["time"] == 1800.0 + 3 * 3600.0
    names = [p.name for p in design_parameters(load_config(data, check_model=False))]
    assert names == [
        "setpoint.initial",
        "setpoint.final",
        "T_supply.value",
        "T_air_in.value",
        "V_air.value",
    ]


def test_the_disturbance_points_hold_the_setpoint_and_step_the_doe_disturbance(valve_cfg):
    data = holdout.holdout_configs(valve_cfg)["disturbance"]
    assert data["doe"]["setpoint"] == {
        "function": "constant",
        "value": {"min": 296.0, "max": 304.0},
    }
    supply = data["doe"]["disturbances"][0]
    assert supply == {
        "variable": "T_supply",
        "function": "step",
        "initial": {"min": 328.15, "max": 338.15},
        "final": {"min": 328.15, "max": 338.15},
    }


def test_the_points_fill_the_envelope_apart_from_the_doe(valve_cfg):
    configs = holdout.holdout_configs(valve_cfg)
    points = holdout.holdout_points(valve_cfg, configs, 50, seed=2)
    kinds = [p["kind"] for p in points]
    assert kinds.count("setpoint") == 35 and kinds.count("disturbance") == 15
    t_air = [p["parameters"]["T_air_in.value"] for p in points]
    assert min(t_air) >= 285.0 and max(t_air) <= 295.0 and max(t_air) - min(t_air) > 8.0
    doe = pipeline.plan(valve_cfg.to_dict())["scenarios"]
    doe_finals = {round(s["parameters"]["setpoint.final"], 9) for s in doe}
    assert not doe_finals & {round(p["parameters"].get("setpoint.final", 0), 9) for p in points}


def test_a_stable_set_passes_and_an_oscillating_one_fails_with_its_points(fopdt_config):
    config = copy.deepcopy(fopdt_config)
    config["suggestion"] = {"holdout": {"n_points": 6, "time_factor": 2.0}}
    cfg = load_config(config)
    # K = 0.5, T = 120 s, L = 20 s: the ultimate gain is about 20 %/K
    held = holdout.run_holdout(cfg, {"calm": (1.0, 400.0, 0.0), "wild": (30.0, 20.0, 0.0)})
    calm, wild = held["calm"], held["wild"]
    assert calm["n"] + calm["n_infeasible"] >= 6 and calm["n"] >= 6
    assert calm["n_pass"] == calm["n"] and calm["failures"] == []
    assert wild["n_pass"] < wild["n"] and wild["n_oscillating"] > 0
    failure = wild["failures"][0]
    assert "oscillation" in failure["reason"] and failure["parameters"]
    assert calm["time"] == 2.0 * 1500.0


def test_close_calls_are_the_passed_points_that_break_tighter_limits(fopdt_config):
    config = copy.deepcopy(fopdt_config)
    config["suggestion"] = {"holdout": {"n_points": 6, "time_factor": 2.0}}
    cfg = load_config(config)
    cons = checks.Constraints.of(cfg)
    x = {"brisk": (8.0, 60.0, 0.0)}
    same = holdout.run_holdout(cfg, x, near=cons)["brisk"]
    assert same["near"] == []  # a point that passes the limits passes them again
    # limits at a millionth: a passed point that overshoots or reverses at all is a close call
    tight = dataclasses.replace(cons.tightened(1e-6), overshoot_floor=0.0)
    held = holdout.run_holdout(cfg, x, near=tight)["brisk"]
    failed = [f["parameters"] for f in held["failures"]]
    assert 0 < len(held["near"]) <= held["n_pass"]
    assert all(c["parameters"] not in failed for c in held["near"])
    overshoots = [c["overshoot"] for c in held["near"]]
    assert overshoots == sorted(overshoots, reverse=True)
    assert "near" not in holdout.run_holdout(cfg, x)["brisk"]


def test_no_holdout_when_it_has_no_points(fopdt_config):
    config = copy.deepcopy(fopdt_config)
    config["suggestion"] = {"holdout": {"n_points": 0}}
    assert holdout.run_holdout(load_config(config), {"a": (1.0, 400.0, 0.0)}) == {}


def test_a_point_the_plant_cannot_hold_is_counted_apart(fopdt_config):
    cfg = load_config(fopdt_config)
    text = json.dumps(cfg.to_dict(), sort_keys=True)
    # y = 288.15 + 0.5 u + d with u in 0..100: at most 338.15 K
    far = json.dumps({"setpoint.initial": 350.0, "setpoint.final": 351.0, "d.value": 0.0})
    near = json.dumps({"setpoint.initial": 293.0, "setpoint.final": 295.0, "d.value": 0.0})
    assert checks.evaluate_point(text, far, [(1.0, 400.0, 0.0)]) == [
        {"kpi": None, "failed": None, "feasible": False}
    ]
    (row,) = checks.evaluate_point(text, near, [(1.0, 400.0, 0.0)])
    assert row["feasible"] and row["kpi"] > 0 and row["overshoot"] == 0.0


def test_a_held_input_range_is_checked_by_name_and_order(fopdt_config):
    config = copy.deepcopy(fopdt_config)
    config["suggestion"] = {
        "holdout": {"inputs": {"d": {"min": 2.0, "max": 1.0}, "T_nowhere": {"min": 0, "max": 1}}}
    }
    with pytest.raises(ConfigError) as caught:
        load_config(config)
    pointers = [i.pointer for i in caught.value.issues]
    assert "/suggestion/holdout/inputs/d/min" in pointers
    config["suggestion"]["holdout"]["inputs"]["d"] = {"min": 1.0, "max": 2.0}
    with pytest.raises(ConfigError) as caught:
        load_config(config)
    assert [i.pointer for i in caught.value.issues] == ["/suggestion/holdout/inputs/T_nowhere"]


def test_the_sample_covers_the_holdable_region_up_to_its_edge(fopdt_config):
    # y = 288.15 + 0.5 u + d with u in 0..100: the plant holds 288.15 + d .. 338.15 + d.
    config = fopdt_config
    config["doe"]["setpoint"] = {
        "function": "step",
        "initial": {"min": 280.0, "max": 296.0},
        "final": {"min": 292.0, "max": 360.0},
    }
    config["suggestion"] = {
        "holdout": {
            "n_points": 20,
            "disturbance_steps": 0.0,
            "edge_share": 0.5,
            "edge_tolerance": 0.005,
        }
    }
    cfg = load_config(config)
    configs = holdout.holdout_configs(cfg)
    texts = holdout.config_texts(cfg)
    points = holdout.feasible_points(cfg, configs, texts, 20, seed=4, mapper=map)
    steps = 8  # ceil(log2(1 / 0.005))
    widest = 360.0 - 292.0  # no bisection interval spans more of the final setpoint
    assert len(points) == 20 and sum(p["edge"] for p in points) >= 10
    for p in points:
        x = p["parameters"]
        top = 338.15 + x["d.value"]
        # holdable, within the feasibility check's tolerance of 1e-3 of the 50 K span
        assert x["setpoint.final"] <= top + 0.05 + 1e-9
        if p["edge"]:  # at the holdable top, or where the line leaves the box
            on_box = min(abs(x["setpoint.initial"] - b) for b in (280.0, 296.0)) < 1e-9 or (
                abs(x["setpoint.final"] - 292.0) < 1e-9
            )
            assert on_box or top - x["setpoint.final"] <= widest / 2**steps + 0.05
        assert p["start_saturated"] == (x["setpoint.initial"] < 288.15 + x["d.value"])
    # drawn beyond what the plant holds: (338.15 + d .. 360) is a third of the final's range
    assert sum(p["moved"] for p in points) >= 3
    assert any(p["start_saturated"] and p["edge"] for p in points)
    assert (
        sum(
            abs(338.15 + p["parameters"]["d.value"] - p["parameters"]["setpoint.final"]) < 0.4
            for p in points
        )
        >= 5
    )


def _placements(cfg, n: int, seed: int, *, static: bool) -> list[dict]:
    configs = holdout.holdout_configs(cfg)
    texts = holdout.config_texts(cfg)
    return holdout.feasible_points(cfg, configs, texts, n, seed, map, static=static)


@pytest.mark.slow
def test_the_span_places_each_point_where_the_full_bisection_does():
    # The pump loop's holdable outlet depends on the air, water and flow it is sampled at:
    # drawn points beyond it move, some start saturated. Placed by the span of the first
    # look's steady-state search or by a preparation at every step, the points are the same.
    cfg = load_config(
        {
            "system": "reheater-pump-loop",
            "controller": {"type": "pid", "kp": 1.2, "ti": 130.0},
            "suggestion": {"holdout": {"n_points": 12}},
        }
    )
    by_span = _placements(cfg, 12, seed=2, static=True)
    assert sum(p["moved"] for p in by_span) >= 3 and any(p["start_saturated"] for p in by_span)
    assert by_span == _placements(cfg, 12, seed=2, static=False)


def test_a_point_the_span_misplaces_is_placed_again_by_preparations(fopdt_config, monkeypatch):
    # A span that holds nothing puts every drawn point beyond the plant's reach at the centre;
    # the full look there disagrees, so the point is placed again, as the full bisection does.
    config = fopdt_config
    config["doe"]["setpoint"]["final"] = {"min": 292.0, "max": 360.0}
    config["suggestion"] = {"holdout": {"n_points": 8, "disturbance_steps": 0.0}}
    cfg = load_config(config)
    expected = _placements(cfg, 8, seed=4, static=False)
    assert sum(p["moved"] for p in expected) >= 1
    monkeypatch.setattr(
        holdout, "_static_row", lambda *a: {"feasible": False, "start_saturated": False}
    )
    assert _placements(cfg, 8, seed=4, static=True) == expected
