"""The summary's suggestion on real runs: its checks, the holdout and the sets beside it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from assessment import pipeline
from assessment.advice import kpi
from assessment.config.loading import load_config
from assessment.loop.scenario import PreparedScenario
from tests.assessment.conftest import fopdt_loop


def loop(fmu) -> dict:
    """The conftest's FOPDT loop with the reference's default Kp and Ti bounds (module-scoped
    fixtures cannot take the function-scoped ``fopdt_config``)."""
    config = fopdt_loop(fmu)
    del config["name"]
    config["simulation"]["reference"] = {"td": [0.0, 60.0], "max_evaluations": 60}
    return config


@pytest.fixture(scope="module")
def summarized(fopdt_fmu):
    config = loop(fopdt_fmu)
    config["suggestion"] = {"holdout": {"n_points": 10, "time_factor": 2.0}}
    planned = pipeline.plan(config)
    results = [pipeline.run_scenario(planned["config"], s) for s in planned["scenarios"]]
    return planned, results, pipeline.summarize(planned["config"], results)


@pytest.mark.slow
def test_the_suggestion_carries_its_checks_and_the_holdout(summarized):
    _, _, summary = summarized
    sug = summary["suggestion"]
    assert set(sug["checks"]) >= {
        "max_overshoot",
        "max_reversals_per_hour",
        "oscillating",
        "margins",
    }
    assert set(sug["checks"]["margins"]) >= {"min_gain_margin", "min_phase_margin", "max_ms"}
    held = summary["holdout"]
    assert held["n"] >= 10 and 0 <= held["n_pass"] <= held["n"]
    assert len(held["failures"]) == held["n"] - held["n_pass"]
    worst = [w for w in summary["falsification"]["worst"] if w["value"] > w["limit"]]
    assert sug["recommended"] == (
        sug["constraints_met"]
        and held["n_pass"] == held["n"]
        and not worst
        and sug["mean_improvement"] > sug["min_improvement"]
    )
    assert sug["action"] == ("apply" if sug["recommended"] else "keep_tested")
    json.dumps(summary, allow_nan=False)


def test_the_cluster_choice_and_the_tested_controller_stand_beside_it(summarized):
    _, _, summary = summarized
    names = [row["set"] for row in summary["comparison"]]
    assert names == ["tested controller", "robust suggestion", "cluster choice (paper)"]
    cluster = summary["cluster_choice"]
    assert (cluster["kp"], cluster["ti"]) == (summary["cluster"]["kp"], summary["cluster"]["ti"])
    assert summary["tested_checks"]["kp"] == 1.0 and summary["tested_checks"]["holdout"]["n"] >= 10


def test_the_suggestions_worst_eta_is_no_worse_than_the_tested_controllers(summarized):
    _, _, summary = summarized
    # the tested controller is one of the search's starting sets; here it meets the constraints
    tested = summary["tested_checks"]
    assert tested["constraints_met"]
    assert summary["suggestion"]["worst_eta"] >= tested["worst_eta"] - 1e-12


def test_the_reported_overshoot_is_the_kpi_of_an_independent_run(summarized):
    planned, _, summary = summarized
    sug = summary["suggestion"]
    cfg = load_config(planned["config"])
    worst = 0.0
    for scenario in planned["scenarios"]:
        prep = PreparedScenario(cfg, scenario["parameters"])
        traj = prep.simulate(cfg.reference_pid(sug["kp"], sug["ti"], sug["td"]))
        worst = max(worst, prep.kpis(traj)["overshoot"])
        row = next(
            r for r in summary["verification"]["scenarios"] if r["index"] == scenario["index"]
        )
        itae = kpi.integral_kpi("itae", traj.t - 600.0, traj.r - traj.y)
        assert row["kpi_suggested"] == pytest.approx(itae, rel=1e-9)
    assert sug["checks"]["max_overshoot"] == pytest.approx(worst, rel=1e-9, abs=1e-12)


def test_a_constant_setpoint_replaces_the_system_types_step():
    cfg = load_config(
        {
            "system": "fopdt",
            "controller": {"type": "pid", "kp": 1.0, "ti": 100.0},
            "doe": {"setpoint": {"function": "constant", "value": {"min": 295.0, "max": 300.0}}},
        },
        check_model=False,
    )
    assert dict(cfg.doe.setpoint.spec) == {
        "function": "constant",
        "value": {"min": 295.0, "max": 300.0},
    }


@pytest.mark.slow
def test_disturbance_steps_at_a_constant_setpoint_run_and_are_checked_without_overshoot(
    fopdt_fmu,
):
    config = loop(fopdt_fmu)
    config["doe"]["n_scenarios"] = 2
    config["doe"]["setpoint"] = {"function": "constant", "value": {"min": 293.0, "max": 295.0}}
    config["doe"]["disturbances"] = [
        {"variable": "d", "function": "step", "initial": 0.0, "final": {"min": 1.0, "max": 3.0}}
    ]
    config["suggestion"] = {"holdout": {"n_points": 0}}
    planned = pipeline.plan(config)
    assert planned["parameter_names"] == ["setpoint.value", "d.final"]
    results = [pipeline.run_scenario(planned["config"], s) for s in planned["scenarios"]]
    assert all(r["status"] == "ok" and 0 < r["eta"] <= 1 + 1e-9 for r in results)
    summary = pipeline.summarize(planned["config"], results)
    # the load step moves y off a setpoint that does not move: no step, no overshoot
    assert summary["suggestion"]["checks"]["max_overshoot"] is None
    assert all(r["overshoot"] is None for r in summary["verification"]["scenarios"])
    assert summary["holdout"] is None


@pytest.mark.slow
def test_the_suggestions_runs_are_kept_and_give_the_verified_kpi(summarized):
    planned, results, summary = summarized
    if not summary["suggestion"]["recommended"]:
        assert not any(s.get("suggested") for s in results)
        return
    by_index = {r["index"]: r for r in summary["verification"]["scenarios"]}
    cfg = load_config(planned["config"])
    for s in results:
        run = s["suggested"]
        assert (run["kp"], run["ti"], run["td"]) == tuple(
            summary["suggestion"][k] for k in ("kp", "ti", "td")
        )
        traj = run["trajectory"]
        # the ITAE of the kept run, by the trapezoidal rule here, against the verification's
        # KPI of its own, separate run
        tau = np.asarray(traj["t"]) - cfg.simulation.initialization_time
        e = np.asarray(traj["r"]) - np.asarray(traj["y"])
        f = tau * np.abs(e)
        itae = float(np.sum((f[1:] + f[:-1]) / 2 * np.diff(tau)))
        assert itae == pytest.approx(by_index[s["index"]]["kpi_suggested"], rel=1e-9)
