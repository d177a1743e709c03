"""The pipeline on a real FMU: plan, run_scenario, summarize, against hand-derived expectations."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import optimize

from assessment import pipeline
from assessment.advice import kpi
from assessment.config.loading import load_config
from assessment.loop.scenario import PreparedScenario
from assessment.reference import search as reference


def test_plan_is_reproducible_and_inside_the_boundaries(fopdt_config):
    a, b = pipeline.plan(fopdt_config), pipeline.plan(fopdt_config)
    assert a["scenarios"] == b["scenarios"]
    assert a["parameter_names"] == ["setpoint.initial", "setpoint.final", "d.value"]
    assert len(a["scenarios"]) == 4
    for s in a["scenarios"]:
        p = s["parameters"]
        assert 292 <= p["setpoint.initial"] <= 296 and -2 <= p["d.value"] <= 2
    fopdt_config["doe"]["seed"] = 8
    assert pipeline.plan(fopdt_config)["scenarios"] != a["scenarios"]
    assert len(a["fmu_sha256"]) == 64


def test_plan_without_ranges_runs_one_scenario(fopdt_config):
    fopdt_config["doe"]["setpoint"] = {"function": "step", "initial": 293.0, "final": 295.0}
    fopdt_config["doe"]["disturbances"] = []
    planned = pipeline.plan(fopdt_config)
    assert planned["scenarios"] == [{"index": 0, "parameters": {}}]
    assert planned["warnings"]


@pytest.fixture
def one_scenario(fopdt_config):
    planned = pipeline.plan(fopdt_config)
    return planned["config"], planned["scenarios"][0]


def test_the_window_starts_at_the_hand_computed_steady_state(one_scenario):
    config, scenario = one_scenario
    result = pipeline.run_scenario(config, scenario)
    assert result["status"] == "ok", result["error"]
    p = scenario["parameters"]
    # FOPDT at steady state: y = y_offset + K u + d  ->  u* = (r0 - y_offset - d) / K
    u_star = (p["setpoint.initial"] - 288.15 - p["d.value"]) / 0.5
    tested = result["tested"]["trajectory"]
    assert tested["t"][0] == 600.0 and tested["t"][-1] == 1500.0
    # the plant sits at y = r_initial, held by u*, until the step moves the PID's output
    assert tested["u"][0] == pytest.approx(
        u_star + 1.0 * (p["setpoint.final"] - p["setpoint.initial"]), abs=1e-6
    )
    assert tested["y"][0] == pytest.approx(p["setpoint.initial"], abs=1e-6)
    assert tested["r"][0] == pytest.approx(p["setpoint.final"])


def test_eta_compares_the_index_kpi_and_cannot_exceed_one(one_scenario):
    config, scenario = one_scenario
    result = pipeline.run_scenario(config, scenario)
    ref, tested = result["reference"], result["tested"]
    assert result["eta"] == pytest.approx(ref["kpis"]["itae"] / tested["kpis"]["itae"])
    # the tested gains are one of the reference's starting points
    assert 0 < result["eta"] <= 1.0
    # the budget counts simulated windows (the step test is one more); past it the search
    # polishes on while it gains, up to EXTEND times the budget
    assert ref["windows"] + 1 <= reference.EXTEND * 60 + 1 and ref["success"]
    # the KPI stored is the KPI of the stored trajectory
    t = np.array(ref["trajectory"]["t"])
    e = np.array(ref["trajectory"]["r"]) - np.array(ref["trajectory"]["y"])
    assert ref["kpis"]["itae"] == pytest.approx(kpi.integral_kpi("itae", t - 600.0, e))
    json.dumps(result, allow_nan=False)


def best_by_brute_force(objective, bounds):
    """A log-spaced grid over Kp, Ti (Td on a line) and an unlimited Nelder-Mead polish."""
    grid = [
        (objective(kp, ti, td), (kp, ti, td))
        for kp in np.geomspace(*bounds["kp"], 14)
        for ti in np.geomspace(*bounds["ti"], 14)
        for td in np.linspace(*bounds["td"], 4)
    ]
    best_f, x = min(grid, key=lambda g: g[0])
    lo = np.log([bounds["kp"][0], bounds["ti"][0]])
    hi = np.log([bounds["kp"][1], bounds["ti"][1]])

    def f(s):
        kp, ti = np.exp(np.clip(s[:2], lo, hi))
        return objective(kp, ti, float(np.clip(s[2], *bounds["td"])))

    res = optimize.minimize(
        f,
        [math.log(x[0]), math.log(x[1]), x[2]],
        method="Nelder-Mead",
        options={"xatol": 1e-7, "fatol": 1e-10, "maxfev": 4000},
    )
    return min(best_f, res.fun)


@pytest.mark.slow
def test_the_reference_comes_within_one_percent_of_brute_force(fopdt_config):
    fopdt_config["simulation"]["reference"]["max_evaluations"] = 150
    planned = pipeline.plan(fopdt_config)
    cfg = load_config(planned["config"])
    prep = PreparedScenario(cfg, planned["scenarios"][1]["parameters"])
    ref = cfg.simulation.reference

    def objective(kp, ti, td):
        return prep.index_value(cfg.reference_pid(kp, ti, td))

    best = best_by_brute_force(objective, {"kp": ref.kp, "ti": ref.ti, "td": ref.td})
    found = pipeline.optimize_scenario(cfg, prep, seed_offset=1)
    # the budget in windows (the step test is one), and the polish past it while it gains
    assert found.windows + 1 <= reference.EXTEND * 150 + 1
    assert found.fun <= best * 1.01


@pytest.mark.slow
def test_summarize_picks_worst_cases_and_verifies_the_suggestion(fopdt_config):
    planned = pipeline.plan(fopdt_config)
    config = planned["config"]
    results = [pipeline.run_scenario(config, s) for s in planned["scenarios"]]
    summary = pipeline.summarize(config, results)
    etas = {r["index"]: r["eta"] for r in results}
    assert summary["n_ok"] == 4 and summary["n_failed"] == 0
    assert summary["worst_cases"] == sorted(etas, key=etas.get)[:5]
    sug = summary["suggestion"]
    assert sug["vendor"]["xp"] == pytest.approx(100.0 / sug["kp"])
    # the verification's figures, recomputed by an independent simulation of the suggestion
    cfg = load_config(config)
    for row in summary["verification"]["scenarios"]:
        scen = planned["scenarios"][row["index"]]
        prep = PreparedScenario(cfg, scen["parameters"])
        traj = prep.simulate(cfg.reference_pid(sug["kp"], sug["ti"], sug["td"]))
        itae = kpi.integral_kpi("itae", traj.t - 600.0, traj.r - traj.y)
        assert row["kpi_suggested"] == pytest.approx(itae, rel=1e-9)
        assert row["improvement"] == pytest.approx(1 - itae / etas_tested(results, row["index"]))
    assert summary["verification"]["mean_improvement"] > 0.5  # the tested loop is sluggish
    json.dumps(summary, allow_nan=False)


def etas_tested(results, index):
    return next(r for r in results if r["index"] == index)["tested"]["kpis"]["itae"]


def test_summarize_with_every_scenario_failed(fopdt_config):
    failed = [
        {
            "index": 0,
            "parameters": {},
            "status": "failed",
            "eta": None,
            "error": {"code": "simulation_failed", "message": "boom"},
        }
    ]
    summary = pipeline.summarize(pipeline.plan(fopdt_config)["config"], failed)
    assert summary["n_failed"] == 1 and summary["suggestion"] is None
    assert summary["failed"][0]["error"]["message"] == "boom"


def test_a_setpoint_step_kicks_the_output_through_the_proportional_term(one_scenario):
    config, scenario = one_scenario
    result = pipeline.run_scenario(config, scenario)
    p = scenario["parameters"]
    u = result["tested"]["trajectory"]["u"]
    u_star = (p["setpoint.initial"] - 288.15 - p["d.value"]) / 0.5
    # first output after the step: u* + Kp (r_final - r_initial), Kp = 1 %/K (within limits)
    kick = u_star + 1.0 * (p["setpoint.final"] - p["setpoint.initial"])
    assert u[0] == pytest.approx(min(max(kick, 0.0), 100.0), abs=1e-6)


@pytest.mark.slow
def test_a_final_setpoint_the_plant_cannot_hold_marks_the_scenario_infeasible(fopdt_config):
    # y = 288.15 + 0.5 u + d with u in 0..100 %: the plant holds 288.15 + d .. 338.15 + d K
    fopdt_config["doe"]["setpoint"]["final"] = {"min": 280.0, "max": 296.0}
    fopdt_config["doe"]["n_scenarios"] = 6
    planned = pipeline.plan(fopdt_config)
    results = [pipeline.run_scenario(planned["config"], s) for s in planned["scenarios"]]
    d = {r["index"]: r["parameters"]["d.value"] for r in results}
    expected = {
        r["index"] for r in results if r["parameters"]["setpoint.final"] < 288.15 + d[r["index"]]
    }
    assert expected, "the design should hold at least one unreachable final setpoint"
    assert {r["index"] for r in results if r["feasible"] is False} == expected
    assert all(
        "no controller can reach it" in " ".join(r["warnings"])
        for r in results
        if r["index"] in expected
    )
    summary = pipeline.summarize(planned["config"], results)
    assert summary["infeasible"] == sorted(expected)
    assert not set(summary["worst_cases"]) & expected
    rows = {r["index"]: r for r in summary["verification"]["scenarios"]}
    assert all(rows[i]["feasible"] is False for i in expected)


@pytest.mark.slow
def test_an_initial_setpoint_out_of_reach_starts_saturated_and_counts(fopdt_config):
    """Initial setpoints below what the plant holds at u = 0 (288.15 + d K), final ones within:
    each scenario starts at the steady state of u = 0, y = 288.15 + d, is flagged
    start_saturated, stays feasible and counts in eta's statistics."""
    fopdt_config["doe"]["setpoint"]["initial"] = {"min": 280.0, "max": 285.0}
    fopdt_config["doe"]["n_scenarios"] = 3
    planned = pipeline.plan(fopdt_config)
    results = [pipeline.run_scenario(planned["config"], s) for s in planned["scenarios"]]
    for r in results:
        assert r["status"] == "ok", r["error"]
        assert r["feasible"] is True and r["start_saturated"] is True
        assert r["start"]["u"] == 0.0 and r["start"]["saturated"] is True
        y0 = 288.15 + r["parameters"]["d.value"]
        assert r["tested"]["trajectory"]["y"][0] == pytest.approx(y0, abs=1e-6)
    summary = pipeline.summarize(planned["config"], results)
    assert summary["infeasible"] == [] and summary["n_infeasible"] == 0
    assert summary["start_saturated"] == [0, 1, 2] and summary["n_start_saturated"] == 3
    assert summary["eta"]["mean"] == pytest.approx(np.mean([r["eta"] for r in results]))


def test_a_reachable_start_is_not_flagged_saturated(one_scenario):
    config, scenario = one_scenario
    result = pipeline.run_scenario(config, scenario)
    assert result["start_saturated"] is False and result["feasible"] is True


def test_a_scenario_the_fmu_refuses_fails_with_its_message_and_the_others_complete():
    # Outdoor temperatures given partly in degrees Celsius: the room model takes kelvin and
    # refuses values outside its declared validity range (200..350 K).
    config = {
        "system": "room-radiator",
        "controller": {"type": "pid", "kp": 10.0, "ti": 1800.0},
        "doe": {
            "n_scenarios": 4,
            "disturbances": [
                {"variable": "T_out", "function": "constant", "value": {"min": 100.0, "max": 290.0}}
            ],
        },
        "simulation": {"time": 7200.0, "reference": {"max_evaluations": 12}},
    }
    planned = pipeline.plan(config)
    results = [pipeline.run_scenario(planned["config"], s) for s in planned["scenarios"]]
    bad = {r["index"] for r in results if r["parameters"]["T_out.value"] < 200.0}
    assert bad and len(bad) < len(results)
    for r in results:
        if r["index"] in bad:
            assert r["status"] == "failed" and r["eta"] is None
            assert "T_out" in r["error"]["message"] and "validity range" in r["error"]["message"]
        else:
            assert r["status"] == "ok" and r["eta"] is not None
    summary = pipeline.summarize(planned["config"], results)
    assert summary["n_failed"] == len(bad)
    assert {f["index"] for f in summary["failed"]} == bad
    assert summary["n_ok"] == len(results) - len(bad)
