"""One assessment through report.html, the results page and the facility manager's report: the
same figures (trace names, titles, axis titles with units), the same labels with units, the
same rounding and the same caveats, since all three take them from ``assessment.report``. And
the facility manager's report in plain words: the verdict first, every abbreviation said in
words where it first appears, the checks without GM, PM or Ms."""

from __future__ import annotations

import html
import json
import re

import pytest
from django.test import Client

from assessment.report import labels
from tests.webapp.harness import make_done_assessment
from webapp.assessments.models import ScenarioResult


@pytest.fixture
def surfaces(people):
    """(assessment, report.html, results page, facility manager's report) of one run, read as
    a viewer; scenario 1's optimum is put on the upper Kp bound, a worst case's caveat."""
    a = make_done_assessment(people.site_a, people.engineer, name="one source")
    worst = a.summary["worst_cases"][0]
    row = ScenarioResult.objects.get(assessment=a, index=worst)
    row.reference = {**row.reference, "on_bound": ["kp_upper", "td_lower"]}
    row.save()
    c = Client()
    c.force_login(people.viewer)
    pages = [
        c.get(url) for url in (f"/assessments/{a.pk}/{p}" for p in ("report.html", "", "report/"))
    ]
    assert [p.status_code for p in pages] == [200, 200, 200]
    return (a, *(p.content.decode() for p in pages))


def page_figures(page: str) -> dict[str, dict]:
    """The figures a page draws: script id -> figure JSON."""
    out = {}
    for name, text in re.findall(
        r'<script type="application/json" id="(fig-[\w-]+)">(.*?)</script>', page, re.S
    ):
        out[name] = json.loads(text)
    return out


def report_figures(page: str) -> list[dict]:
    """The figures of report.html in order (Plotly.newPlot(id, data, layout, config))."""
    decoder, out = json.JSONDecoder(), []
    for match in re.finditer(r"Plotly\.newPlot\(\s*\"[^\"]+\",\s*", page):
        data, end = decoder.raw_decode(page, match.end())
        layout, _ = decoder.raw_decode(page, page.index("{", end))
        out.append({"data": data, "layout": layout})
    return out


def spec(figure: dict) -> dict:
    """What a reader sees of a figure apart from its data: trace names and types, the title,
    every axis title (2-D axes and the 3-D scene's)."""
    layout = figure["layout"]
    axes = {
        k: (v.get("title") or {}).get("text")
        for k, v in layout.items()
        if re.fullmatch(r"[xy]axis\d*", k)
    }
    for k, v in (layout.get("scene") or {}).items():
        if k.endswith("axis"):
            axes[f"scene.{k}"] = (v.get("title") or {}).get("text")
    return {
        "traces": [(t.get("name"), t.get("type")) for t in figure["data"]],
        "title": (layout.get("title") or {}).get("text"),
        "axes": axes,
    }


def test_report_html_and_the_pages_draw_the_same_figures(surfaces):
    a, report_html, results_page, fm_report = surfaces
    step, eta_params, eta_scenarios = (spec(f) for f in report_figures(report_html))
    page = {k: spec(v) for k, v in page_figures(results_page).items()}
    fm = {k: spec(v) for k, v in page_figures(fm_report).items()}
    assert page["fig-step"] == step == fm["fig-step"]
    assert page["fig-eta-params"] == eta_params
    assert page["fig-eta-scenarios"] == eta_scenarios == fm["fig-eta-scenarios"]
    # the units of the run on every axis
    assert step["axes"]["yaxis"] == "y, r (K)" and step["axes"]["yaxis2"] == "u (%)"
    assert eta_params["axes"]["scene.xaxis"] == "Kp (%/K)"
    assert set(eta_scenarios["axes"].values()) == {"setpoint, final (K)", "d (K)"}
    # the optimal reference in the legend, rounded as the tables round
    ref = a.results.get(index=a.summary["worst_cases"][0]).reference
    assert f"Kp {labels.num(ref['kp'])}, Ti {labels.num(ref['ti'])}" in step["traces"][3][0]


def test_report_html_and_the_results_page_have_the_same_labels_and_numbers(surfaces):
    a, report_html, results_page, fm_report = surfaces
    heads = [
        html.unescape(h)
        for h in re.findall(r'<th scope="col"[^>]*title="[^"]*"[^>]*>(.*?)</th>', results_page)
    ]
    wanted = [
        "setpoint, final (K)",
        "d (K)",
        "optimal ITAE (K·s²)",
        "optimal Kp (%/K)",
        "optimal Ti (s)",
    ]
    for label in wanted:
        assert label in heads, (label, heads)
        assert html.escape(label) in report_html or label in report_html, label
    assert "setpoint.final" not in re.sub(r"<script.*?</script>", "", report_html, flags=re.S)
    eta = a.summary["eta"]
    for value in (eta["mean"], eta["min"], eta["max"]):
        assert labels.num(value) in results_page and labels.num(value) in report_html
    how_well = re.search(r'<p id="how-well">(.*?)</p>', fm_report, re.S).group(1)
    assert how_well in report_html  # the same sentence, word for word


def test_the_csv_carries_every_column_the_page_table_shows(surfaces, people):
    a, _, results_page, _ = surfaces
    keys = re.findall(r'<th scope="col"[^>]*title="([^"]*)"', results_page)
    assert "suggested_itae" in keys and "improvement" in keys
    c = Client()
    c.force_login(people.viewer)
    header = c.get(f"/assessments/{a.pk}/scenarios.csv").content.decode().splitlines()[0]
    assert set(keys) <= set(header.split(",")), set(keys) - set(header.split(","))


def test_the_caveat_of_an_optimum_on_its_bound_is_on_every_surface_that_shows_eta(surfaces):
    _, report_html, results_page, fm_report = surfaces
    words = "In some of the worst situations the best PID setting found sits on the edge"
    assert words in report_html and words in results_page and words in fm_report
    assert "Kp at its upper bound" in fm_report and "Td at its lower" not in fm_report


#: Abbreviations the facility manager's report may use, each with the words that must come
#: with its first appearance.
EXPLAINED = {
    "PID": "PID controller (proportional-integral-derivative",
    "Kp": "proportional gain Kp",
    "Ti": "reset time Ti",
    "Td": "derivative time Td",
    "Xp": "proportional band Xp",
    "Tn": "reset time Tn",
    "Tv": "derivative time Tv",
    "ITAE": "the ITAE, the control error over time",
    "η": "share of the best reachable performance",
}


def visible_text(page: str) -> str:
    """The report's text as read: the article without scripts and tags."""
    body = re.search(r'<article class="report-page">(.*)</article>', page, re.S).group(1)
    body = re.sub(r"<script.*?</script>", " ", body, flags=re.S)
    return html.unescape(re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", body)))


def test_the_facility_managers_report_gives_the_verdict_first_in_plain_words(surfaces):
    _, _, _, fm_report = surfaces
    text = visible_text(fm_report)
    verdict = html.unescape(re.search(r'id="verdict">(.*?)</p>', fm_report, re.S).group(1))
    assert verdict.startswith("Verdict: ") and text.index(verdict) < text.index("What was tested")
    for word, explanation in EXPLAINED.items():
        first = re.search(rf"(?<![\w-]){re.escape(word)}(?![\w-])", text)
        if first is None:
            continue
        around = text[max(0, first.start() - 60) : first.end() + 80]
        assert explanation in around, (word, around)
    for jargon in ("GM", "PM", "Ms", "KPI", "holdout", "cluster"):
        assert not re.search(rf"\b{jargon}\b", text), jargon
    checks = re.search(r'id="plain-checks">(.*?)</table>', fm_report, re.S).group(1)
    assert "Robust against model errors" in checks and re.search(r"<td>(yes|no)</td>", checks)
