"""The one rule that decides whether a set is recommended (assessment.advice.recommendation)."""

from __future__ import annotations

import dataclasses

from assessment.advice import recommendation
from assessment.advice.checks import Constraints

CONS = Constraints(
    max_overshoot=10.0,
    overshoot_floor=0.0,
    max_reversals_per_hour=20.0,
    reversal_deadband=1.0,
    check_oscillation=True,
    amplitude=0.2,
    count=4,
    min_half_period=10.0,
    min_gain_margin=None,
    min_phase_margin=None,
    max_ms=1.01,
)


def report(improvement, *, ms=1.009, overshoot=0.0, met=True, held=(50, 50), violations=()):
    return {
        "kp": 0.891,
        "ti": 900.0,
        "td": 0.0,
        "mean_improvement": improvement,
        "constraints_met": met,
        "violations": list(violations),
        "checks": {
            "max_overshoot": overshoot,
            "max_reversals_per_hour": 1.0,
            "margins": {"min_gain_margin": 30.0, "min_phase_margin": 80.0, "max_ms": ms},
        },
        "holdout": {"n": held[0], "n_pass": held[1]},
    }


TESTED = {"violations": [{"index": None, "reason": "Ms 1.35 above 1.01"}]}


def test_a_set_that_meets_the_constraints_but_is_610_percent_worse_is_not_recommended():
    v = recommendation.decide(report(-6.10), feasible=True, cons=CONS, margin=0.05, tested=TESTED)
    assert v["recommended"] is False
    assert v["status"] == "no_improvement" and v["action"] == "keep_tested"
    # Ms 1.009 against 1.01: 0.1 % of the limit left, within BINDING_SHARE: it binds.
    assert [b["constraint"] for b in v["binding"]] == ["ms"]
    assert abs(v["binding"][0]["slack"] - (1.01 - 1.009) / 1.01) < 1e-12
    text = v["statement"]
    assert "Ms <= 1.01" in text and "610 % worse than the tested controller" in text
    assert "Ms 1.35 above 1.01" in text and text.endswith("Keep the tested controller.")
    assert "suggest" not in text.lower()


def test_an_improvement_at_the_margin_is_not_enough_and_one_beyond_it_is():
    at = recommendation.decide(report(0.05), feasible=True, cons=CONS, margin=0.05)
    beyond = recommendation.decide(report(0.0501), feasible=True, cons=CONS, margin=0.05)
    assert at["recommended"] is False and at["status"] == "no_improvement"
    assert beyond["recommended"] is True and beyond["action"] == "apply"


def test_a_set_that_fails_one_holdout_point_is_not_recommended_whatever_it_gains():
    v = recommendation.decide(report(0.7, held=(50, 49)), feasible=True, cons=CONS, margin=0.05)
    assert (v["recommended"], v["status"]) == (False, "fails_holdout")
    assert "fails 1 of 50 holdout points" in v["statement"]


def test_a_surviving_falsification_point_is_named_in_the_verdict():
    worst = {
        "constraint": "overshoot",
        "parameters": {"r.initial": 290.0, "r.final": 295.684, "T_air_in.value": 293.0},
        "value": 13.4,
        "limit": 10.0,
    }
    v = recommendation.decide(report(0.7), feasible=True, cons=CONS, margin=0.05, falsified=worst)
    assert (v["recommended"], v["status"]) == (False, "fails_falsification")
    assert "r.final = 295.7" in v["statement"] and "13.4 against 10" in v["statement"]


def test_constraint_values_take_the_sense_of_each_limit():
    cons = dataclasses.replace(CONS, min_gain_margin=2.0, min_phase_margin=45.0)
    rows = {
        r["constraint"]: r
        for r in recommendation.constraint_values(report(0.5, overshoot=12.0), cons)
    }
    assert abs(rows["overshoot"]["slack"] - (10.0 - 12.0) / 10.0) < 1e-12  # broken: negative
    assert abs(rows["gain_margin"]["slack"] - (30.0 - 2.0) / 2.0) < 1e-12  # lower limit
    assert abs(rows["phase_margin"]["slack"] - (80.0 - 45.0) / 45.0) < 1e-12


def test_a_recommendation_says_what_holding_the_first_sets_failed_points_cost():
    rep = report(0.49, ms=1.0)
    rep["refinements"] = [
        {
            "kp": 2.49,
            "ti": 492.8,
            "holdout_failures": 4,
            "falsification_failures": 0,
            "mean_improvement": 0.66,
            "points": [{"parameters": {"T_air_in.value": 289.0}, "reason": "overshoot 12.1 %"}],
        }
    ]
    v = recommendation.decide(rep, feasible=True, cons=CONS, margin=0.05)
    assert v["recommended"]
    assert "was 66 % better but failed 4 operating points" in v["statement"]
    assert "T_air_in.value = 289: overshoot 12.1 %" in v["statement"]
    assert v["statement"].endswith("the suggestion keeps 49 %.")
