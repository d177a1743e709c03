"""The pump loop held to Ms <= 1.01 (the case of issue #21): every set that meets it is far
slower than the tested PI, so the engine recommends none, keeps the tested controller and says
that Ms binds and what it costs."""

from __future__ import annotations

import pytest

from assessment import pipeline
from assessment.report import narrative

pytestmark = pytest.mark.filterwarnings("ignore::assessment.fmi.fmu_description.FmuWarning")


@pytest.fixture(scope="module")
def summarized():
    config = {
        "system": {"type": "reheater-pump-loop"},
        "controller": {"type": "pid", "kp": 1.2, "ti": 130.0, "td": 0.0},
        "doe": {
            "n_scenarios": 4,
            "seed": 1,
            "setpoint": {
                "function": "step",
                "initial": {"min": 292.0, "max": 294.0},
                "final": {"min": 296.0, "max": 298.0},
            },
            "disturbances": [
                {
                    "variable": "T_air_in",
                    "function": "constant",
                    "value": {"min": 285.0, "max": 288.0},
                }
            ],
        },
        "simulation": {"reference": {"max_evaluations": 40}},
        "suggestion": {
            "constraints": {"max_ms": 1.01},
            "holdout": {"n_points": 4, "refine_rounds": 0, "time_factor": 1.0},
            "falsification": {"evaluations": 10},
        },
    }
    plan = pipeline.plan(config)
    results = [pipeline.run_scenario(plan["config"], s) for s in plan["scenarios"]]
    return plan, results, pipeline.summarize(plan["config"], results)


@pytest.mark.slow
def test_no_set_is_recommended_and_ms_binds(summarized):
    plan, results, summary = summarized
    sug = summary["suggestion"]
    assert sug["recommended"] is False and sug["action"] == "keep_tested"
    assert sug["status"] in ("no_improvement", "fails_constraints")
    assert sug["mean_improvement"] < 0  # slower than the tested PI, on average
    assert sug["binding"][0]["constraint"] == "ms"
    assert sug["binding"][0]["value"] == pytest.approx(sug["checks"]["margins"]["max_ms"])
    if sug["status"] == "no_improvement":  # meets Ms <= 1.01, at the limit
        assert sug["statement"].startswith("With Ms <= 1.01 the best set found")
    else:  # no set within the bounds reaches it: the closest is named
        assert "above 1.01" in sug["statement"]
    assert f"{-100 * sug['mean_improvement']:.0f} % worse than the tested" in sug["statement"]
    # the tested PI misses the limit itself (its Ms on the identified models)
    assert summary["tested_checks"]["checks"]["margins"]["max_ms"] > 1.01
    assert any("Ms" in v["reason"] for v in sug["tested_misses"])
    # nothing calls the set suggested, and its runs are not kept
    assert not any(s.get("suggested") for s in results)
    text = narrative.report_text(
        {"config": plan["config"], "scenarios": results, "summary": summary}
    )
    assert text["change"].startswith("Keep the controller as it is")
    assert not any("Apply the suggestion" in s for s in text["next_steps"])
