"""The results contract: scenario results and summaries turn into the dicts the pipeline hands
on and back, and one constructor gives every failed scenario."""

from __future__ import annotations

import json

import pytest

from assessment import contract, pipeline
from assessment.errors import SimulationError
from tests.assessment.conftest import fopdt_loop


@pytest.fixture(scope="module")
def run(fopdt_fmu):
    config = fopdt_loop(fopdt_fmu)
    config["doe"]["n_scenarios"] = 2
    plan = pipeline.plan(config)
    results = [pipeline.run_scenario(plan["config"], s) for s in plan["scenarios"]]
    return plan, results, pipeline.summarize(plan["config"], results)


@pytest.mark.slow
def test_a_scenario_result_turns_into_the_same_json_and_back(run):
    _, results, _ = run
    for r in results:
        typed = contract.ScenarioResult.from_dict(r)
        assert typed.ok and typed.tested.kpis["itae"] == r["tested"]["kpis"]["itae"]
        assert typed.start.u == r["start"]["u"] and typed.eta == r["eta"]
        assert json.dumps(typed.to_dict()) == json.dumps(r)  # same keys in the same order


def test_a_summary_turns_into_the_same_json_and_back(run):
    _, _, summary = run
    typed = contract.Summary.from_dict(summary)
    assert typed.n_scenarios == 2 and typed.eta.min == summary["eta"]["min"]
    assert "holdout" in typed.parts and typed.suggestion["kp"] == summary["suggestion"]["kp"]
    assert json.dumps(typed.to_dict()) == json.dumps(summary)


def test_the_eta_of_a_result_is_the_ratio_of_the_optimal_to_the_tested_kpi(run):
    plan, results, _ = run
    index = plan["config"]["kpi"]["index"]
    for r in results:
        assert r["eta"] == pytest.approx(r["reference"]["kpis"][index] / r["tested"]["kpis"][index])


@pytest.mark.parametrize(
    "error, code, message",
    [
        (
            SimulationError("the FMU stopped at t = 3 s"),
            "simulation_failed",
            "the FMU stopped at t = 3 s",
        ),
        ({"code": "time_limit", "message": "too long"}, "time_limit", "too long"),
        (
            ZeroDivisionError("float division by zero"),
            "internal_error",
            "ZeroDivisionError: float division by zero",
        ),
    ],
)
def test_a_failed_result_has_every_key_of_a_result_and_the_reason(error, code, message):
    failed = contract.failed_result({"index": 3, "parameters": {"p": 1.5}}, error)
    assert list(failed) == list(contract.ScenarioResult(0, {}).to_dict())
    assert failed["index"] == 3 and failed["parameters"] == {"p": 1.5}
    assert failed["status"] == "failed" and failed["error"] == {"code": code, "message": message}
    assert failed["tested"] is None and failed["reference"] is None and failed["eta"] is None


def test_a_failed_part_fails_the_combined_result_with_its_reason(run):
    plan, results, _ = run
    scenario = plan["scenarios"][0]
    failed = pipeline.failed_result(scenario, SimulationError("no reference"))
    combined = pipeline.combine(plan["config"], results[0], failed)
    assert combined["status"] == "failed" and combined["error"]["message"] == "no reference"
    assert combined["eta"] is None and combined["tested"] == results[0]["tested"]
