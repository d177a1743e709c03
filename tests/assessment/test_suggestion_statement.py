"""The sentence of a suggestion that is not recommended names its reasons in parentheses, and
leaves the parentheses out when no violation is named (it read "not recommended ()")."""

from __future__ import annotations

from assessment.suggestion import _verdict


def test_the_reasons_are_named_in_parentheses():
    report = {
        "constraints_met": False,
        "violations": [{"index": 2, "reason": "overshoot 14 % > 10 %"}],
        "mean_improvement": None,
    }
    statement = _verdict(report, feasible=True)["statement"]
    assert statement.endswith("not recommended (scenario 2: overshoot 14 % > 10 %).")


def test_no_violation_named_gives_no_empty_parentheses():
    report = {"constraints_met": False, "violations": [], "mean_improvement": 0.25}
    statement = _verdict(report, feasible=False)["statement"]
    assert "()" not in statement
    assert "the best found is shown, not recommended. Verified mean improvement" in statement
