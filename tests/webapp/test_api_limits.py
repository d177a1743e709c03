"""Hostile API bodies and suffix URLs answer JSON 4xx/2xx, never a 500 or an HTML page."""

from __future__ import annotations

import json

import pytest
from rest_framework.authtoken.models import Token
from rest_framework.test import APIClient

from tests.webapp.harness import fopdt_config, make_done_assessment

pytestmark = pytest.mark.django_db


@pytest.fixture()
def api(people):
    token, _ = Token.objects.get_or_create(user=people.engineer)
    client = APIClient()
    client.credentials(HTTP_AUTHORIZATION=f"Token {token.key}")
    return client


def post_text(api, text: str):
    return api.generic("POST", "/api/assessments/", text, content_type="application/json")


def body(people, config_text: str) -> str:
    return '{"site": ' + str(people.site_a.pk) + ', "config": ' + config_text + "}"


def test_nan_in_a_config_is_a_json_400_naming_the_field(api, people):
    config = json.dumps(fopdt_config(2)).replace('"step": 1.0', '"step": NaN')
    response = post_text(api, body(people, config))
    assert response.status_code == 400 and response["Content-Type"] == "application/json"
    assert "/config/simulation/step: must be a finite number, not NaN" in response.json()["detail"]


def test_a_body_nested_5000_deep_is_a_json_400(api, people):
    response = post_text(api, body(people, '{"a":' * 5000 + "1" + "}" * 5000))
    assert response.status_code == 400 and response["Content-Type"] == "application/json"
    assert "deeper than 32 levels" in response.json()["detail"]


def test_a_50_mb_body_is_a_json_400(api, people):
    response = post_text(api, body(people, '{"name": "' + "x" * (50 << 20) + '"}'))
    assert response.status_code == 400 and response["Content-Type"] == "application/json"
    assert response.json()["detail"] == "the request body is larger than 10 MB"


def test_a_config_too_costly_is_a_400_naming_the_fields(api, people):
    config = fopdt_config(2)
    config["simulation"]["step"] = 1e-9
    response = api.post(
        "/api/assessments/", {"site": people.site_a.pk, "config": config}, format="json"
    )
    assert response.status_code == 400
    [issue] = response.json()["config"]
    assert issue["pointer"] == "/simulation/step" and "steps per simulation" in issue["message"]


@pytest.mark.parametrize("suffix", ["kpis.csv", "kpis.json", "results.json", "scenarios.json"])
def test_suffix_urls_of_an_assessment_answer(api, people, suffix):
    a = make_done_assessment(people.site_a, people.engineer)
    response = api.get(f"/api/assessments/{a.pk}/{suffix}")
    assert response.status_code == 200, response.content[:300]


def test_suffix_url_of_a_scenario_answers(api, people):
    a = make_done_assessment(people.site_a, people.engineer)
    response = api.get(f"/api/assessments/{a.pk}/scenarios/0.json")
    assert response.status_code in (200, 404), response.content[:300]
    assert response.status_code != 500


@pytest.mark.parametrize(
    "change, pointer",
    [
        (lambda c: c["system"].update(parameters={"K": 1e307}), "/system/parameters/K"),
        (
            lambda c: c["doe"]["disturbances"][0].update(value={"min": -1e307, "max": 1.0}),
            "/doe/disturbances/0/value/min",
        ),
        (
            lambda c: c["simulation"].update(reference={"kp": [0.1, 1e307]}),
            "/simulation/reference/kp/1",
        ),
    ],
)
def test_a_non_physical_magnitude_is_a_400_at_its_pointer(api, people, change, pointer):
    config = fopdt_config(2)
    change(config)
    response = api.post(
        "/api/assessments/", {"site": people.site_a.pk, "config": config}, format="json"
    )
    assert response.status_code == 400, response.content[:500]
    issues = {i["pointer"]: i["message"] for i in response.json()["config"]}
    assert pointer in issues, issues
    assert "physical" in issues[pointer]
