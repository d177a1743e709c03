"""One scenario table: the command line's scenarios.csv, the web download and the API's table
have the same columns and rows for the same results."""

from __future__ import annotations

import csv
import io

import pytest
from rest_framework.authtoken.models import Token

from assessment import cli
from assessment.advice import kpi
from tests.webapp.harness import computed_fopdt, make_done_assessment
from tests.webapp.test_truth import viewer


def test_the_command_line_csv_and_the_web_and_api_downloads_are_one_table(people, tmp_path):
    a = make_done_assessment(people.site_a, people.engineer)
    data = computed_fopdt(2)
    names = data["plan"]["parameter_names"]
    path = tmp_path / "scenarios.csv"
    cli._write_scenarios_csv(path, names, data["scenarios"], data["summary"])
    by_cli = path.read_text(encoding="utf-8")

    web = viewer(people).get(f"/assessments/{a.pk}/scenarios.csv").content.decode()
    token = Token.objects.create(user=people.viewer).key
    api = viewer(people)
    api.defaults["HTTP_AUTHORIZATION"] = f"Token {token}"
    by_kpis = api.get(f"/api/assessments/{a.pk}/kpis/?format=csv").content.decode()
    by_results = api.get(f"/api/assessments/{a.pk}/results/?format=csv").content.decode()
    assert web == by_cli
    assert by_kpis == by_cli
    assert by_results == by_cli

    header, *rows = list(csv.reader(io.StringIO(by_cli)))
    assert header == [
        "index",
        "status",
        "feasible",
        *names,
        "eta",
        "worst_case",
        *(f"tested_{k}" for k in kpi.ALL_NAMES),
        "optimal_kp",
        "optimal_ti",
        "optimal_td",
        *(f"optimal_{k}" for k in kpi.ALL_NAMES),
        "suggested_itae",  # the verified suggestion, as the results page shows it
        "improvement",
        "reason",
    ]
    table = [dict(zip(header, r, strict=True)) for r in rows]
    worst = set(data["summary"]["worst_cases"])
    for row, s in zip(table, data["scenarios"], strict=True):
        assert int(row["index"]) == s["index"]
        assert row["worst_case"] == str(s["index"] in worst)
        assert float(row["optimal_kp"]) == s["reference"]["kp"]
        assert float(row["tested_itae"]) == s["tested"]["kpis"]["itae"]
        assert float(row["eta"]) == s["eta"]
        checked = {v["index"]: v for v in data["summary"]["verification"]["scenarios"]}
        assert float(row["improvement"]) == checked[s["index"]]["improvement"]


def test_the_command_line_and_the_web_time_series_have_the_same_columns_and_values(
    people, tmp_path
):
    a = make_done_assessment(people.site_a, people.engineer)
    s = computed_fopdt(2)["scenarios"][0]
    cli.write_series(tmp_path, s)
    by_cli = list(csv.reader((tmp_path / "scenario_000.csv").open(encoding="utf-8")))
    web = viewer(people).get(f"/assessments/{a.pk}/scenarios/0/timeseries.csv").content.decode()
    by_web = list(csv.reader(io.StringIO(web)))
    tested, optimal = s["tested"]["trajectory"], s["reference"]["trajectory"]
    z = sorted(tested["z"])
    assert by_cli[0] == by_web[0]
    assert by_cli[0][:6] == ["time", "r", "tested_y", "tested_u", "optimal_y", "optimal_u"]
    # the recommended suggestion's run, which the summary kept (FOPDT: recommended)
    assert computed_fopdt(2)["summary"]["suggestion"]["recommended"]
    suggested = s["suggested"]["trajectory"]
    assert by_cli[0][6:8] == ["suggested_y", "suggested_u"]
    assert by_cli[0][8:] == [f"z.{n}" for n in z] + [
        f"{run}.{n}"
        for run, traj in (("tested", tested), ("optimal", optimal), ("suggested", suggested))
        for n in sorted(traj.get("outputs") or {})
    ]
    assert len(by_cli) == len(by_web) == 1 + len(tested["t"])
    for i in (1, len(tested["t"]) // 2, len(tested["t"])):
        expected = [tested["t"][i - 1], tested["r"][i - 1], tested["y"][i - 1]]
        expected += [tested["u"][i - 1], optimal["y"][i - 1], optimal["u"][i - 1]]
        expected += [suggested["y"][i - 1], suggested["u"][i - 1]]
        # the command line writes 12 significant digits, the web app every digit
        assert [float(v) for v in by_cli[i][:8]] == pytest.approx(expected, rel=1e-11)
        assert [float(v) for v in by_web[i][:8]] == expected


def test_the_scenario_figure_plots_tested_optimal_and_suggested_together(people):
    a = make_done_assessment(people.site_a, people.engineer)
    sug = a.summary["suggestion"]
    body = viewer(people).get(f"/assessments/{a.pk}/scenarios/0/figure.json").json()
    names = [t.get("name") or "" for t in body["data"]]
    for run in ("tested controller", "optimal reference PID", "suggested PID"):
        assert f"y, {run}" in {n.split(" (")[0] for n in names}
        assert f"u, {run}" in {n.split(" (")[0] for n in names}
    label = next(n for n in names if n.startswith("y, suggested PID"))
    assert label.startswith(f"y, suggested PID (Kp {sug['kp']:.3g}"[:24])
