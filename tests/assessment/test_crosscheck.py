"""The cross-check of the references: constructed cases whose outcome is worked out by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from assessment import pipeline
from assessment.advice import analysis
from assessment.config.loading import load_config
from assessment.loop.scenario import PreparedScenario
from assessment.reference import crosscheck
from assessment.reference import search as reference


def test_nearest_neighbours_on_a_line_by_hand():
    points = np.array([[0.0], [1.0], [3.0], [10.0]])
    near = crosscheck.nearest_neighbours(points, 2)
    # distances: 0-1: 1, 0-3: 3, 1-3: 2, 3-10: 7
    assert near.tolist() == [[1, 2], [0, 2], [1, 0], [2, 1]]


def test_nearest_neighbours_weigh_each_parameter_by_its_span():
    # Column 2 spans 1000 times column 1: unnormalised, it alone would decide.
    points = np.array([[0.0, 0.0], [1.0, 100.0], [0.1, 1000.0]])
    # normalised: (0, 0), (1, 0.1), (0.1, 1): from (0, 0), (1, 0.1) lies at 1.005, (0.1, 1) at 1.005
    # too; from (1, 0.1): (0, 0) at 1.005 against (0.1, 1) at 1.27
    assert crosscheck.nearest_neighbours(points, 1)[1].tolist() == [0]


def test_sources_are_the_shared_ones_and_the_neighbours_never_the_scenario_itself():
    results = [{"index": i, "parameters": {"a": float(a)}} for i, a in enumerate([0, 1, 3, 10])]
    sources = crosscheck.sources_by_target(results, [0, 1, 2, 3], shared=[3], neighbours=1)
    assert sources == {0: [3, 1], 1: [3, 0], 2: [3, 1], 3: [2]}


# KPI of scenario i at (kp, ti, td): 1 + (kp - c_i)^2 (its optimum kp = c_i, KPI 1).
CENTRES = {0: 1.0, 1: 2.0, 2: 5.0}


def _kpi(i: int, x) -> float:
    return 1.0 + (x[0] - CENTRES[i]) ** 2


def _results(ref_kp: dict[int, float]) -> list[dict]:
    out = []
    for i, kp in ref_kp.items():
        tested = 20.0
        own = _kpi(i, (kp,))
        out.append(
            {
                "index": i,
                "parameters": {"a": float(i)},
                "status": "ok",
                "feasible": True,
                "tested": {"kpis": {"itae": tested}},
                "reference": {"kp": kp, "ti": 100.0, "td": 0.0, "fun": own, "nfev": 150,
                              "kpis": {"itae": own}},
                "eta": analysis.eta(own, tested),
            }
        )  # fmt: skip
    return out


def _evaluate(config_json, parameters_json, xs, u_start=None, limit=None):
    i = int(json.loads(parameters_json)["a"])
    return [_kpi(i, x) for x in xs]


def _polish(config_json, parameters_json, start, u_start=None, budget=None):
    i = int(json.loads(parameters_json)["a"])
    found = reference.optimize_reference(
        lambda kp, ti, td: _kpi(i, (kp, ti, td)),
        bounds={"kp": (0.1, 50.0), "ti": (100.0, 100.0), "td": (0.0, 0.0)},
        method="polish",
        max_evaluations=budget,
        hints=[start],
    )
    return {"kp": found.kp, "ti": found.ti, "td": found.td, "fun": found.fun,
            "nfev": found.nfev, "kpis": {"itae": found.fun}}  # fmt: skip


@pytest.fixture
def cfg(fopdt_config):
    return load_config(pipeline.plan(fopdt_config)["config"])


def test_an_optimum_that_beats_a_reference_replaces_it_and_its_eta(cfg):
    # Scenario 1's search ended at kp = 4: KPI 1 + 2^2 = 5. Scenario 0's optimum kp = 1 scores
    # 1 + 1^2 = 2 there, scenario 2's kp = 5 scores 1 + 3^2 = 10: scenario 0's beats it, and
    # the polish from kp = 1 finds kp = 2, KPI 1, eta 1/20.
    results = _results({0: 1.0, 1: 4.0, 2: 5.0})
    scored = crosscheck.cross_check(cfg, results, evaluate=_evaluate, polish=_polish)
    on_1 = {row["source"]: row["kpi"] for row in scored if row["target"] == 1}
    assert on_1 == {0: 2.0, 2: 10.0}
    ref = {r["index"]: r["reference"] for r in results}
    assert [ref[i]["beaten_by"] for i in (0, 1, 2)] == [None, 0, None]
    assert all(ref[i]["cross_checked"] for i in (0, 1, 2))
    # (the polish stops at its tolerances: about 1e-4 of the KPI)
    assert ref[1]["kp"] == pytest.approx(2.0, abs=0.02)
    assert ref[1]["kpis"]["itae"] == pytest.approx(1.0, abs=1e-3)
    assert results[1]["eta"] == ref[1]["kpis"]["itae"] / 20.0
    assert ref[1]["search"]["kp"] == 4.0 and ref[1]["search"]["fun"] == 5.0
    # scored: 2 sources, then the polish's own simulations
    assert ref[1]["cross_nfev"] > 2 and ref[0]["cross_nfev"] == 2


def test_references_that_no_other_optimum_beats_stay_as_they_are(cfg):
    results = _results({0: 1.0, 1: 2.0, 2: 5.0})
    before = json.loads(json.dumps(results))
    crosscheck.cross_check(cfg, results, evaluate=_evaluate, polish=_polish)
    for old, new in zip(before, results, strict=True):
        assert new["reference"]["beaten_by"] is None
        assert new["eta"] == old["eta"]
        assert {k: new["reference"][k] for k in old["reference"]} == old["reference"]


def test_infeasible_and_failed_scenarios_are_not_checked(cfg):
    results = _results({0: 1.0, 1: 4.0, 2: 5.0})
    results[1]["feasible"] = False
    crosscheck.cross_check(cfg, results, evaluate=_evaluate, polish=_polish)
    assert results[1]["reference"]["cross_checked"] is False
    assert results[1]["reference"]["beaten_by"] is None and results[1]["reference"]["kp"] == 4.0


@pytest.mark.slow
def test_summarize_repairs_a_reference_on_the_real_fmu(fopdt_config):
    """Scenario 1's reference is set to the tested PI itself (eta 1): the optimum of another
    scenario beats it, the summary replaces it with one whose re-simulated ITAE is lower."""
    planned = pipeline.plan(fopdt_config)
    config = planned["config"]
    results = [pipeline.run_scenario(config, s) for s in planned["scenarios"]]
    bad = results[1]
    tested_kpis = bad["tested"]["kpis"]
    bad["reference"].update(kp=1.0, ti=400.0, td=0.0, fun=tested_kpis["itae"], kpis=tested_kpis)
    bad["eta"] = 1.0
    summary = pipeline.summarize(config, results)
    ref = results[1]["reference"]
    assert ref["beaten_by"] in {0, 2, 3}
    assert ref["kpis"]["itae"] < tested_kpis["itae"]
    cfg = load_config(config)
    prep = PreparedScenario(cfg, planned["scenarios"][1]["parameters"])
    again = prep.index_value(cfg.reference_pid(ref["kp"], ref["ti"], ref["td"]))
    assert ref["kpis"]["itae"] == pytest.approx(again, rel=1e-9)
    assert results[1]["eta"] == pytest.approx(again / tested_kpis["itae"], rel=1e-9)
    assert len(ref["trajectory"]["y"]) == len(bad["tested"]["trajectory"]["y"])
    beaten = [row for row in summary["cross_kpi"] if row["target"] == 1]
    assert min(row["kpi"] for row in beaten) < tested_kpis["itae"]
    assert summary["eta"]["min"] <= results[1]["eta"] + 1e-12
    json.dumps(summary, allow_nan=False)
