"""One scenario table: the command line's scenarios.csv, the web download and the API's table
have the same columns and rows for the same results."""

from __future__ import annotations

import csv
import io

from rest_framework.authtoken.models import Token

from assessment import cli, kpi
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
