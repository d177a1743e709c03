"""One rule for CSV on every list endpoint, and the OpenAPI schema shown inline."""

from __future__ import annotations

import csv
import io

import pytest
from django.test import Client
from rest_framework.authtoken.models import Token

from tests.webapp.harness import make_done_assessment
from tests.webapp.test_truth import with_infeasible


@pytest.fixture
def api(people):
    token = Token.objects.create(user=people.viewer).key
    return Client(HTTP_AUTHORIZATION=f"Token {token}")


def rows_of(response) -> list[dict]:
    assert response.status_code == 200, response.content[:300]
    assert response["Content-Type"].startswith("text/csv")
    return list(csv.DictReader(io.StringIO(response.content.decode())))


@pytest.mark.parametrize("endpoint", ["results", "scenarios", "kpis"])
def test_scenario_endpoints_answer_csv_with_status_and_reason(people, api, endpoint):
    a = with_infeasible(people.site_a, people.engineer)
    rows = rows_of(api.get(f"/api/assessments/{a.pk}/{endpoint}/?format=csv"))
    assert [r["index"] for r in rows] == ["0", "1"]
    assert [r["status"] for r in rows] == ["infeasible", "ok"]
    assert "no controller can reach it" in rows[0]["reason"]


def test_the_scenarios_csv_flattens_nested_objects_into_columns(people, api):
    a = make_done_assessment(people.site_a, people.engineer)
    rows = rows_of(api.get(f"/api/assessments/{a.pk}/scenarios/?format=csv"))
    assert "parameters.setpoint.final" in rows[0] and "kpi_tested.itae" in rows[0]
    assert float(rows[0]["kpi_tested.itae"]) == a.results.get(index=0).kpi_tested["itae"]


@pytest.mark.parametrize("url", ["/api/assessments/", "/api/sites/", "/api/system-models/"])
def test_other_list_endpoints_answer_csv_with_every_row(people, api, url):
    for i in range(3):
        make_done_assessment(people.site_a, people.engineer, name=f"list {i}")
    rows = rows_of(api.get(f"{url}?format=csv&page_size=1"))
    expected = {"/api/assessments/": 3, "/api/sites/": 1, "/api/system-models/": 0}[url]
    assert len(rows) == expected


def test_the_schema_opens_in_a_browser_as_json_or_yaml(people):
    c = Client()
    c.force_login(people.viewer)
    page = c.get("/api/schema/", HTTP_ACCEPT="text/html,application/xhtml+xml,*/*;q=0.8")
    assert page.status_code == 200
    assert page["Content-Type"].startswith("application/json")
    assert page["Content-Disposition"] == "inline"
    assert page.json()["openapi"].startswith("3.")
    yaml = c.get("/api/schema/?format=yaml")
    assert yaml["Content-Type"].startswith("application/yaml")
    assert yaml["Content-Disposition"] == "inline"
    assert yaml.content.decode().startswith("openapi:")
