"""One status per scenario from its flags (assessment.advice.outcome)."""

from __future__ import annotations

from assessment.advice import outcome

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


def test_the_command_lines_csv_and_json_give_the_status_reason_and_no_eta(tmp_path):
    import csv
    import json

    from assessment.cli import _write_scenarios_csv

    infeasible = {
        "index": 0,
        "parameters": {"p": 1.0},
        "status": "ok",
        "feasible": False,
        "infeasible_reason": WHY,
        "eta": 1.0,
        "tested": {"kpis": {}},
        "reference": {"kp": 1.0, "ti": 10.0, "td": 0.0, "kpis": {}},
        "error": None,
    }
    _write_scenarios_csv(tmp_path / "s.csv", ["p"], [infeasible], {})
    row = next(csv.DictReader(open(tmp_path / "s.csv")))
    assert (row["status"], row["feasible"], row["eta"], row["reason"]) == (
        "infeasible",
        "False",
        "",
        WHY,
    )
    assert json.loads(json.dumps(outcome.public(infeasible)))["status"] == "infeasible"
