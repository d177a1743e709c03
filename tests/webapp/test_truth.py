"""The result pages, downloads and API say what is true of infeasible scenarios, suggestions on
a search bound and comparisons (one status, its reason, the same sentences everywhere)."""

from __future__ import annotations

import csv
import io
import json
import re

import pytest
from django.test import Client

from tests.webapp.harness import make_done_assessment, purge_queue
from webapp.assessments.models import Assessment, ScenarioResult

REASON = (
    "the initial setpoint 10 lies outside what the plant holds at steady state with the output "
    "between its limits (12.5..30 for y): no controller can reach it"
)


def with_infeasible(site, user, *, name="Infeasible one", indices=(0,)):
    """A done assessment of two scenarios whose ``indices`` are infeasible, summarised so."""
    a = make_done_assessment(site, user, name=name)
    ScenarioResult.objects.filter(assessment=a, index__in=indices).update(
        feasible=False, infeasible_reason=REASON, eta=1.0
    )
    summary = dict(a.summary)
    kept = [r.eta for r in a.results.all() if r.index not in indices]
    summary["n_infeasible"] = len(indices)
    summary["worst_cases"] = [i for i in summary["worst_cases"] if i not in indices]
    summary["infeasible"] = list(indices)
    summary["eta"] = {
        "mean": sum(kept) / len(kept) if kept else None,
        "median": kept[0] if kept else None,
        "min": min(kept, default=None),
        "max": max(kept, default=None),
    }
    if not kept:
        summary.update(worst_cases=[], suggestion=None, verification=None, cluster=None)
    a.summary = summary
    a.save()
    return a


def viewer(people) -> Client:
    c = Client()
    c.force_login(people.viewer)
    return c


def test_results_table_shows_the_infeasible_status_its_reason_and_no_bold_eta(people):
    a = with_infeasible(people.site_a, people.engineer)
    page = viewer(people).get(f"/assessments/{a.pk}/").content.decode()
    row = re.search(r'<tr class="[^"]*infeasible[^"]*" data-index="0">(.*?)</tr>', page, re.S)
    assert row, "row 0 is marked infeasible"
    assert '<span class="status infeasible"' in row.group(1)
    assert "no controller can reach it" in row.group(1)  # the reason, not a tooltip only
    assert "<b>1.00</b>" not in row.group(1) and 'class="excluded"' in row.group(1)


def test_scenarios_csv_has_status_feasible_reason_and_eta_only_where_it_counts(people):
    a = with_infeasible(people.site_a, people.engineer)
    body = viewer(people).get(f"/assessments/{a.pk}/scenarios.csv").content.decode()
    rows = {int(r["index"]): r for r in csv.DictReader(io.StringIO(body))}
    assert (rows[0]["status"], rows[0]["feasible"], rows[0]["eta"]) == ("infeasible", "False", "")
    assert rows[0]["reason"] == REASON
    assert (rows[1]["status"], rows[1]["feasible"], rows[1]["reason"]) == ("ok", "True", "")
    assert float(rows[1]["eta"]) == pytest.approx(a.summary["eta"]["mean"])


def test_results_json_and_api_give_the_infeasible_status_and_reason(people):
    a = with_infeasible(people.site_a, people.engineer)
    c = viewer(people)
    doc = json.loads(c.get(f"/assessments/{a.pk}/results.json").content)
    s0 = doc["scenarios"][0]
    assert (s0["status"], s0["feasible"], s0["reason"], s0["eta"]) == (
        "infeasible",
        False,
        REASON,
        None,
    )
    api = c.get(f"/api/assessments/{a.pk}/scenarios/").json()["results"]
    assert [(s["status"], s["feasible"]) for s in api] == [("infeasible", False), ("ok", True)]
    assert api[0]["reason"] == REASON and api[0]["eta"] is None
    one = c.get(f"/api/assessments/{a.pk}/scenarios/0/").json()
    assert one["status"] == "infeasible"
    kpis = c.get(f"/api/assessments/{a.pk}/kpis/").json()
    assert kpis["columns"][:3] == ["index", "status", "feasible"]
    assert kpis["rows"][0][1:3] == ["infeasible", False]


def test_figures_draw_infeasible_scenarios_grey_outside_the_colour_scale(people):
    a = with_infeasible(people.site_a, people.engineer)
    page = viewer(people).get(f"/assessments/{a.pk}/").content.decode()
    figure = json.loads(
        re.search(r'id="fig-eta-params">(.*?)</script>', page, re.S)
        .group(1)
        .replace("\\u003c", "<")
    )
    names = [t["name"] for t in figure["data"]]
    assert names == ["scenarios", "infeasible (no η)"]
    coloured, grey = figure["data"]
    assert "colorscale" in coloured["marker"] and "colorscale" not in grey["marker"]
    assert "scenario 0" in grey["text"][0] and all("scenario 0" not in t for t in coloured["text"])


def test_step_response_of_an_infeasible_scenario_shows_the_steady_state_and_reason(people):
    a = with_infeasible(people.site_a, people.engineer)
    figure = viewer(people).get(f"/assessments/{a.pk}/scenarios/0/figure.json").json()
    assert "infeasible" in figure["layout"]["title"]["text"]
    assert "no controller can reach it" in figure["layout"]["title"]["text"]
    setpoint = figure["data"][0]
    assert setpoint["name"] == "setpoint r"
    x = setpoint["x"]
    # Plotly's typed arrays come base64 encoded; the shaded part before the step is a shape.
    shade = figure["layout"]["shapes"][0]
    assert shade["x0"] < 0 <= shade["x1"] + 1e-9
    assert x  # drawn


def test_a_suggestion_on_a_search_bound_carries_the_caveat_on_page_and_report(people):
    a = make_done_assessment(people.site_a, people.engineer, name="on the bound")
    summary = dict(a.summary)
    summary["suggestion"] = {**summary["suggestion"], "kp": 50.0}
    a.summary = summary
    a.save()
    c = viewer(people)
    page = c.get(f"/assessments/{a.pk}/").content.decode()
    caveat = re.search(r'id="bound-caveat">(.*?)</div>', page, re.S).group(1)
    assert "Kp 50.0 %/K is the upper bound" in caveat
    assert (
        "Kp 50.0 %/K is the upper bound" in c.get(f"/assessments/{a.pk}/report/").content.decode()
    )
    html = c.get(f"/assessments/{a.pk}/report.html").content.decode()
    assert "Kp 50.0 %/K is the upper bound" in html


def test_report_page_and_report_html_say_the_same_about_infeasible_scenarios(people):
    a = with_infeasible(people.site_a, people.engineer)
    c = viewer(people)
    page = c.get(f"/assessments/{a.pk}/report/").content.decode()
    html = c.get(f"/assessments/{a.pk}/report.html").content.decode()
    how_well = re.search(r'<p id="how-well">(.*?)</p>', page, re.S).group(1)
    assert "the one situation the plant can reach" in how_well
    assert how_well in html  # the same sentence, word for word
    assert "1 of 2 situations cannot be reached by any controller" in page
    assert "1 of 2 situations cannot be reached by any controller" in html


def test_report_of_a_run_where_every_scenario_is_infeasible_says_why(people):
    a = with_infeasible(people.site_a, people.engineer, indices=(0, 1))
    page = viewer(people).get(f"/assessments/{a.pk}/report/").content.decode()
    assert "Not known yet" not in page
    assert "in none of the 2 situations can the plant hold the setpoint" in page
    assert "no controller can reach it" in page


def test_compare_leaves_infeasible_scenarios_out_and_sums_up_the_feasible_ones(people):
    a = with_infeasible(people.site_a, people.engineer, name="before")
    b = make_done_assessment(people.site_a, people.engineer, name="after")
    ScenarioResult.objects.filter(assessment=b, index=0).update(kpi_tested={"itae": 1.0})
    page = viewer(people).get(f"/assessments/compare/?a={a.pk}&b={b.pk}").content.decode()
    row0 = re.search(r'<tr data-index="0"[^>]*>(.*?)</tr>', page, re.S).group(1)
    assert "not compared" in row0 and "%" not in row0
    assert re.search(r'id="n-both">1<', page)
    kept = ScenarioResult.objects.get(assessment=a, index=1)
    assert f"{kept.eta:.3f}" in re.search(r'id="eta-both">(.*?)<', page).group(1)


def test_compare_opens_with_two_different_assessments(people):
    first = make_done_assessment(people.site_a, people.engineer, name="first")
    second = make_done_assessment(people.site_a, people.engineer, name="second")
    page = viewer(people).get("/assessments/compare/").content.decode()
    a = re.search(r'<select name="a".*?<option value="(\d+)" selected', page, re.S).group(1)
    b = re.search(r'<select name="b".*?<option value="(\d+)" selected', page, re.S).group(1)
    assert {int(a), int(b)} == {first.pk, second.pk}


def test_no_minus_zero_percent_for_a_run_that_changes_nothing(people):
    a = make_done_assessment(people.site_a, people.engineer, name="same")
    summary = dict(a.summary)
    summary["verification"] = {**summary["verification"], "mean_improvement": -0.001}
    a.summary = summary
    a.save()
    c = viewer(people)
    assert "-0 %" not in c.get(f"/assessments/{a.pk}/").content.decode()
    assert "stays about the same" in c.get(f"/assessments/{a.pk}/report/").content.decode()


def test_rerun_with_the_suggestion_starts_a_clone_with_it_and_opens_the_compare(people):
    purge_queue()
    a = make_done_assessment(people.site_a, people.engineer, name="tune me")
    c = Client()
    c.force_login(people.engineer)
    page = c.get(f"/assessments/{a.pk}/").content.decode()
    assert 'id="rerun-suggested"' in page
    response = c.post(f"/assessments/{a.pk}/rerun-suggested/")
    new = Assessment.objects.exclude(pk=a.pk).get(cloned_from=a)
    assert response.status_code == 302
    assert response["Location"] == f"/assessments/compare/?a={a.pk}&b={new.pk}"
    s = a.summary["suggestion"]
    assert (new.config["controller"]["kp"], new.config["controller"]["ti"]) == (s["kp"], s["ti"])
    assert new.status == "queued"
    compare = c.get(response["Location"]).content.decode()
    assert f'data-assessment="{new.pk}"' in compare  # follows B until it is done
    purge_queue()


def test_a_viewer_gets_no_rerun_button(people):
    a = make_done_assessment(people.site_a, people.engineer)
    assert (
        'id="rerun-suggested"' not in viewer(people).get(f"/assessments/{a.pk}/").content.decode()
    )


def test_next_steps_name_the_suggestion_and_the_infeasible_points(people):
    a = with_infeasible(people.site_a, people.engineer)
    page = viewer(people).get(f"/assessments/{a.pk}/").content.decode()
    steps = re.search(r'id="next-steps">(.*?)</section>', page, re.S).group(1)
    kp = a.summary["suggestion"]["kp"]
    assert "Apply the suggestion" in steps and f"{kp:.3g}"[:3] in steps
    assert "infeasible" in steps and "Calibrate the model" in steps


def test_run_again_asks_before_it_deletes_results(people):
    a = make_done_assessment(people.site_a, people.engineer)
    c = Client()
    c.force_login(people.engineer)
    page = c.get(f"/assessments/{a.pk}/").content.decode()
    form = re.search(r"<form[^>]*action=\"/assessments/\d+/start/\"[^>]*>", page).group(0)
    assert "data-confirm=" in form and "deletes the 2 stored scenario results" in form


def test_a_scenario_that_starts_saturated_counts_and_says_so(people):
    a = make_done_assessment(people.site_a, people.engineer)
    row = ScenarioResult.objects.get(assessment=a, index=0)
    row.start = {**(row.start or {}), "saturated": True}
    row.save()
    page = viewer(people).get(f"/assessments/{a.pk}/").content.decode()
    cells = re.search(r'<tr[^>]*data-index="0">(.*?)</tr>', page, re.S).group(1)
    assert (
        '<span class="status ok"' in cells
        and "starts with the controller output at a limit" in cells
    )
    assert "<b>" in cells  # its eta counts


def test_compare_with_b_still_queued_says_so_and_claims_no_counts(people):
    a = make_done_assessment(people.site_a, people.engineer, name="before")
    b = Assessment.objects.create(
        site=people.site_a,
        created_by=people.engineer,
        name="after",
        config=a.config,
        status="queued",
    )
    page = viewer(people).get(f"/assessments/compare/?a={a.pk}&b={b.pk}").content.decode()
    assert 'id="waiting-b"' in page and "Queued" in page
    assert "do not share the same scenarios" not in page
    assert 'id="n-both"' not in page and "plotly" not in page  # no figure drawn, none loaded
    b.status = "done"
    b.summary, b.plan = a.summary, a.plan
    b.save()
    for r in a.results.all():
        r.pk, r.assessment = None, b
        r.save()
    page = viewer(people).get(f"/assessments/compare/?a={a.pk}&b={b.pk}").content.decode()
    assert 'id="waiting-b"' not in page and 'id="n-both"' in page
    assert "do not share the same scenarios" not in page
