"""One status per scenario from its flags (assessment.outcome)."""

from __future__ import annotations

from assessment import outcome

WHY = "the lowest setpoint 1 lies outside ...: no controller can reach it"


def test_a_feasible_run_is_ok_and_counts():
    o = outcome.of({"status": "ok", "feasible": True})
    assert (o.status, o.counted, o.reason, o.feasible) == ("ok", True, "", True)


def test_an_infeasible_run_has_its_own_status_and_reason_and_does_not_count():
    o = outcome.of({"status": "ok", "feasible": False, "infeasible_reason": WHY})
    assert (o.status, o.counted, o.reason, o.feasible) == ("infeasible", False, WHY, False)


def test_an_older_result_finds_its_reason_among_the_warnings():
    o = outcome.of({"status": "ok", "feasible": False, "warnings": ["other", WHY]})
    assert o.reason == WHY


def test_a_failed_run_carries_its_error_message():
    o = outcome.of({"status": "failed", "error": {"message": "solver diverged"}})
    assert (o.status, o.counted, o.reason, o.feasible) == ("failed", False, "solver diverged", None)


def test_a_decided_status_comes_back_as_it_is():
    public = outcome.public({"status": "ok", "feasible": False, "infeasible_reason": WHY})
    assert outcome.of(public).status == "infeasible"
    assert public["eta"] is None


def test_a_saturated_start_is_a_note_on_a_scenario_that_still_counts():
    o = outcome.of({"status": "ok", "feasible": True, "start_saturated": True})
    assert o.counted and o.notes == (outcome.START_SATURATED_NOTE,)


def test_statuses_sort_usable_first():
    assert sorted(outcome.ORDER, key=outcome.ORDER.get) == ["ok", "infeasible", "failed"]
