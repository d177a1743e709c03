"""A set that meets a tight Ms limit only by making control worse is no suggestion anywhere: the
results page, the facility manager's report, the downloaded report.html and the API all say to
keep the tested controller and which constraint binds, and no page offers a re-run with it."""

from __future__ import annotations

import pytest
from django.test import Client
from rest_framework.authtoken.models import Token

from tests.webapp.harness import make_done_assessment

_COMPUTED: dict = {}


def tight_ms_summary() -> dict:
    """The engine's summary of the 2-scenario FOPDT config held to Ms <= 1.04 (the tested PI
    reaches Ms 1.15; every set within the limit is slower)."""
    if not _COMPUTED:
        from assessment import pipeline
        from tests.assessment.configs import fopdt_config

        config = fopdt_config(2)
        config["suggestion"] = {
            "constraints": {"max_ms": 1.04},
            "holdout": {"n_points": 6, "refine_rounds": 0},
            "falsification": {"evaluations": 20},
        }
        plan = pipeline.plan(config)
        scenarios = [pipeline.run_scenario(plan["config"], s) for s in plan["scenarios"]]
        _COMPUTED["summary"] = pipeline.summarize(plan["config"], scenarios)
    return _COMPUTED["summary"]


@pytest.fixture
def kept(people):
    a = make_done_assessment(people.site_a, people.engineer)
    a.summary = tight_ms_summary()
    a.save()
    return a


def test_the_engine_keeps_the_tested_controller_and_names_the_binding_ms(kept):
    sug = kept.summary["suggestion"]
    assert sug["recommended"] is False and sug["action"] == "keep_tested"
    assert sug["mean_improvement"] <= 0.05
    assert [b["constraint"] for b in sug["binding"]][:1] == ["ms"]
    assert "Ms <= 1.04" in sug["statement"]


def test_no_page_or_report_calls_it_suggested_or_offers_a_rerun(kept, people):
    c = Client()
    c.force_login(people.engineer)
    detail = c.get(f"/assessments/{kept.pk}/").content.decode()
    report = c.get(f"/assessments/{kept.pk}/report/").content.decode()
    download = c.get(f"/assessments/{kept.pk}/report.html").content.decode()
    assert "Keep the tested controller" in detail
    assert "Suggested PID" not in detail and 'id="rerun-suggested"' not in detail
    assert "robust suggestion" not in detail
    assert "Keep the controller as it is" in report and "Set the controller to" not in report
    assert "Apply the suggestion" not in report
    assert "<h2>Suggested parameters</h2>" not in download
    assert "Keep the tested controller" in download
    for page in (detail, report, download):
        assert "Ms &lt;= 1.04" in page or "Ms <= 1.04" in page
    for page in (detail, download):
        assert "A search of 20 operating points for the set found" in page


def test_the_api_carries_the_same_verdict(kept, people):
    token = Token.objects.create(user=people.engineer).key
    api = Client(HTTP_AUTHORIZATION=f"Token {token}")
    body = api.get(f"/api/assessments/{kept.pk}/").json()
    sug = body["summary"]["suggestion"]
    assert (sug["recommended"], sug["action"], sug["status"]) == (
        False,
        "keep_tested",
        "no_improvement",
    )
    assert sug["binding"][0]["limit"] == 1.04
