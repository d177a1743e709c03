"""The sentence of a set that is not recommended names its reasons in parentheses, and leaves
the parentheses out when no violation is named (it read "not recommended ()"); a set that
meets the constraints on every scenario and fails holdout points only says so."""

from __future__ import annotations

from assessment.advice import recommendation
from tests.assessment.test_recommendation import CONS


def _decide(report, *, feasible=True):
    return recommendation.decide(report, feasible=feasible, cons=CONS, margin=0.05)


def test_the_reasons_are_named_in_parentheses():
    report = {
        "constraints_met": False,
        "violations": [{"index": 2, "reason": "overshoot 14 % > 10 %"}],
        "mean_improvement": None,
        "checks": {},
    }
    statement = _decide(report)["statement"]
    assert "every scenario (scenario 2: overshoot 14 % > 10 %); the best set found" in statement


def test_no_violation_named_gives_no_empty_parentheses():
    report = {"constraints_met": False, "violations": [], "mean_improvement": 0.25, "checks": {}}
    statement = _decide(report, feasible=False)["statement"]
    assert "()" not in statement
    assert "on every scenario; the best set found is 25 % better" in statement


def test_holdout_points_only_are_named_as_the_reason():
    report = {
        "constraints_met": False,
        "violations": [],
        "mean_improvement": 0.4,
        "checks": {},
        "holdout": {"n": 50, "n_pass": 47},
    }
    verdict = _decide(report)
    assert verdict["status"] == "fails_holdout" and not verdict["recommended"]
    assert "fails 3 of 50 holdout points" in verdict["statement"]
