"""Parts of the workflow and the result pages that need no worker."""

from __future__ import annotations

import csv
import io
import json
from datetime import timedelta

import pytest
from django.test import Client
from django.utils import timezone

from tests.webapp.harness import computed_fopdt, fopdt_config, make_done_assessment
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status


@pytest.mark.parametrize(
    "n, max_tasks", [(1, 64), (20, 64), (64, 64), (65, 64), (1000, 64), (7, 3)]
)
def test_batches_cover_every_scenario_once_within_the_task_limit(n, max_tasks):
    batches = workflow.scenario_batches(n, max_tasks)
    flat = [i for b in batches for i in b]
    assert flat == list(range(n))
    assert len(batches) <= max_tasks and all(batches)
    if n <= max_tasks:
        assert all(len(b) == 1 for b in batches)  # one task per scenario while that is cheap


def test_storing_a_scenario_twice_keeps_one_row_with_the_latest(people):
    a = Assessment.objects.create(site=people.site_a, name="x", config=fopdt_config(2))
    first = computed_fopdt(2)["scenarios"][0]
    workflow.store_scenario(a.pk, first)
    changed = {**first, "eta": 0.5, "warnings": ["again"]}
    workflow.store_scenario(a.pk, changed)
    rows = ScenarioResult.objects.filter(assessment=a)
    assert rows.count() == 1
    assert rows[0].eta == 0.5 and rows[0].warnings == ["again"]


def test_an_infeasible_scenario_is_stored_and_marked_in_the_table(people, client):
    from webapp.assessments.results import scenario_dict

    a = make_done_assessment(people.site_a, people.engineer)
    client.force_login(people.engineer)
    assert 'class="status infeasible"' not in client.get(f"/assessments/{a.pk}/").content.decode()
    row = ScenarioResult.objects.get(assessment=a, index=0)
    row.feasible = False
    row.save()
    assert scenario_dict(row)["feasible"] is False
    page = client.get(f"/assessments/{a.pk}/").content.decode()
    assert 'class="status infeasible"' in page


def test_progress_counts_done_scenarios_and_estimates_time_left(people):
    now = timezone.now()
    a = Assessment.objects.create(
        site=people.site_a,
        name="p",
        config=fopdt_config(8),
        status=Status.RUNNING,
        n_scenarios=8,
        started_at=now - timedelta(seconds=20),
    )
    p = a.progress(2)
    assert (p["n_done"], p["n_total"], p["percent"]) == (2, 8, 25.0)
    # 2 scenarios in 20 s: 6 more take about 60 s.
    assert p["time_left_s"] == pytest.approx(60.0, abs=0.5)
    a.status = Status.DONE
    a.finished_at = now
    assert a.progress(8)["percent"] == 100.0 and a.progress(8)["time_left_s"] is None


def test_starting_a_running_assessment_is_refused(people, django_capture_on_commit_callbacks):
    a = Assessment.objects.create(site=people.site_a, name="x", config=fopdt_config(2))
    with django_capture_on_commit_callbacks(execute=False):
        workflow.start(a)
    with pytest.raises(workflow.WorkflowError):
        workflow.start(a)
    assert workflow.cancel(a) and not workflow.cancel(a)


def test_restart_clears_old_results_and_resume_keeps_them(
    people, django_capture_on_commit_callbacks
):
    a = make_done_assessment(people.site_a, people.engineer)
    with django_capture_on_commit_callbacks(execute=False):
        workflow.start(a, resume=True)
    assert ScenarioResult.objects.filter(assessment=a).count() == 2
    workflow.cancel(a)
    with django_capture_on_commit_callbacks(execute=False):
        workflow.start(a)
    a.refresh_from_db()
    assert ScenarioResult.objects.filter(assessment=a).count() == 0 and a.summary is None


def test_tasks_of_an_old_run_do_nothing(people):
    from webapp.assessments.tasks import run_scenarios, summarize_assessment

    a = make_done_assessment(people.site_a, people.engineer)
    a.status = Status.RUNNING
    a.run_token = "new"
    a.save()
    ScenarioResult.objects.filter(assessment=a).delete()
    assert run_scenarios.run(a.pk, "old", [0, 1]) == 0
    assert summarize_assessment.run(a.pk, "old") is False
    assert not ScenarioResult.objects.filter(assessment=a).exists()


def test_scenario_task_stores_what_the_pipeline_returns(people):
    """The task body run in this process: rows equal pipeline.run_scenario's output."""
    from webapp.assessments.tasks import run_scenarios, summarize_assessment

    a = make_done_assessment(people.site_a, people.engineer)
    ScenarioResult.objects.filter(assessment=a).delete()
    Assessment.objects.filter(pk=a.pk).update(status=Status.RUNNING, summary=None)
    assert run_scenarios.run(a.pk, a.run_token, [0, 1]) == 2
    assert run_scenarios.run(a.pk, a.run_token, [0, 1]) == 0  # already stored: nothing redone
    expected = computed_fopdt(2)["scenarios"]
    for row, s in zip(
        ScenarioResult.objects.filter(assessment=a).order_by("index"), expected, strict=True
    ):
        assert row.eta == pytest.approx(s["eta"], rel=1e-12)
        assert row.reference["ti"] == pytest.approx(s["reference"]["ti"], rel=1e-12)
        assert row.feasible is s["feasible"] is True
        assert row.start == s["start"]  # the verification restarts from it
    assert summarize_assessment.run(a.pk, a.run_token) is True
    a.refresh_from_db()
    assert a.status == Status.DONE
    assert a.summary["suggestion"] == computed_fopdt(2)["summary"]["suggestion"]


def test_csv_and_json_downloads_hold_the_stored_numbers(people):
    a = make_done_assessment(people.site_a, people.engineer)
    c = Client()
    c.force_login(people.viewer)
    rows = list(
        csv.DictReader(io.StringIO(c.get(f"/assessments/{a.pk}/scenarios.csv").content.decode()))
    )
    expected = computed_fopdt(2)["scenarios"]
    assert [int(r["index"]) for r in rows] == [0, 1]
    for r, s in zip(rows, expected, strict=True):
        assert float(r["eta"]) == s["eta"]  # full precision survives
        assert float(r["tested_itae"]) == s["tested"]["kpis"]["itae"]
        assert float(r["optimal_kp"]) == s["reference"]["kp"]
        for name, value in s["parameters"].items():
            assert float(r[name]) == value
    body = json.loads(c.get(f"/assessments/{a.pk}/results.json").content)
    assert body["summary"] == computed_fopdt(2)["summary"]
    assert [s["eta"] for s in body["scenarios"]] == [s["eta"] for s in expected]
    series = c.get(f"/assessments/{a.pk}/scenarios/0/timeseries.csv").content.decode().splitlines()
    assert series[0].startswith("time,r,tested_y,tested_u,optimal_y,optimal_u")
    assert len(series) == 1 + len(expected[0]["tested"]["trajectory"]["t"])


def test_report_speaks_plain_language_with_the_numbers(people):
    a = make_done_assessment(people.site_a, people.engineer)
    c = Client()
    c.force_login(people.viewer)
    page = c.get(f"/assessments/{a.pk}/report/").content.decode()
    summary = computed_fopdt(2)["summary"]
    mean_pct = f"{100 * summary['eta']['mean']:.0f} %"
    improvement = f"{100 * summary['verification']['mean_improvement']:.0f} %"
    assert "What was tested" in page and "in 2 operating situations" in page
    assert mean_pct in page and improvement in page
    assert "proportional band Xp" in page
    assert "@media print" in open("webapp/static/webapp/style.css").read()


def test_compare_pairs_scenarios_by_index(people):
    a = make_done_assessment(people.site_a, people.engineer, name="before")
    b = make_done_assessment(people.site_a, people.engineer, name="after")
    ScenarioResult.objects.filter(assessment=b, index=1).update(eta=0.9)
    c = Client()
    c.force_login(people.viewer)
    page = c.get(f"/assessments/compare/?a={a.pk}&b={b.pk}").content.decode()
    assert 'id="compare-table"' in page and "0.900" in page
    assert "do not share the same scenarios" not in page  # same config, same plan


def test_the_summary_task_stores_a_reference_the_cross_check_replaced(people):
    """Scenario 1 stored with the tested PI as its reference (eta 1): the other scenario's
    optimum beats it, and the task writes the new reference, its KPIs, eta and series."""
    import copy

    from webapp.assessments import timeseries
    from webapp.assessments.results import results_dict
    from webapp.assessments.tasks import summarize_assessment

    a = make_done_assessment(people.site_a, people.engineer)
    bad = copy.deepcopy(computed_fopdt(2)["scenarios"][1])
    tested = bad["tested"]
    bad["reference"].update(kp=1.0, ti=400.0, td=0.0, kpis=dict(tested["kpis"]))
    bad["reference"]["trajectory"] = tested["trajectory"]
    for key in ("cross_checked", "beaten_by", "cross_nfev", "search"):
        bad["reference"].pop(key, None)
    bad["eta"] = 1.0
    workflow.store_scenario(a.pk, bad)
    Assessment.objects.filter(pk=a.pk).update(status=Status.RUNNING, summary=None)
    assert summarize_assessment.run(a.pk, a.run_token) is True
    row = ScenarioResult.objects.get(assessment=a, index=1)
    assert row.reference["beaten_by"] == 0 and row.reference["cross_checked"] is True
    assert row.kpi_reference["itae"] < tested["kpis"]["itae"]
    assert row.eta == pytest.approx(row.kpi_reference["itae"] / tested["kpis"]["itae"])
    series = timeseries.unpack(row.timeseries)
    assert series["reference"]["y"].tolist() != tested["trajectory"]["y"]
    assert series["tested"]["y"].tolist() == pytest.approx(tested["trajectory"]["y"])
    doc = results_dict(Assessment.objects.get(pk=a.pk))
    assert [s["reference"]["cross_checked"] for s in doc["scenarios"]] == [True, True]
    assert doc["summary"]["eta"]["max"] == pytest.approx(
        max(doc["scenarios"][i]["eta"] for i in (0, 1))
    )
