"""The live session's page, its polling JSON, the users' session list and the OpenAPI document."""

from __future__ import annotations

import pytest
from django.test import Client
from rest_framework.authtoken.models import Token
from rest_framework.test import APIClient

from assessment.loop import live
from tests.webapp.harness import fopdt_config
from webapp.assessments.models import Assessment, Status
from webapp.live import flow as liveflow
from webapp.live import store as livestore
from webapp.live.models import LiveSession


@pytest.fixture
def running(people):
    """An external assessment with a session whose loop has done two steps (driven here)."""
    config = fopdt_config(1)
    config["controller"] = {"type": "external"}
    a = Assessment.objects.create(
        site=people.site_a, name="live", config=config, status=Status.RUNNING
    )
    s = LiveSession.objects.create(assessment=a, index=0, token=liveflow.new_token())
    store = livestore.store()
    store.prepare(s.pk, 1, s.token, clear=True)
    channel = livestore.StoreChannel(store, s.pk, 1)
    channel.begin(
        live.SessionInfo(
            scenario=0,
            n_steps=601,
            h=1.0,
            t0=300.0,
            u_min=0.0,
            u_max=100.0,
            action="direct",
            step_timeout=30.0,
            connect_timeout=900.0,
            pacing=None,
            start={"r": 10.0, "y": 10.0, "u": 8.0},
        )
    )
    u_prev = 8.0
    for k in range(3):  # the controller answers steps 0 and 1 with 50 and 51 %
        row = [live.Row(k - 1, 299.0 + k, 9.0 + k, 20.0, {}, u_prev)] if k else []
        channel.publish(live.Observation(k, 300.0 + k, 10.0 + k, 20.0, {}, u_prev), row)
        if k < 2:
            assert store.submit(s.pk, s.token, k, 50.0 + k).code == "ok"
            u_prev = channel.receive(k, 1.0).u
    LiveSession.objects.filter(pk=s.pk).update(state="running")
    yield a, LiveSession.objects.get(pk=s.pk)
    store.discard(s.pk)


def api_for(user) -> APIClient:
    token, _ = Token.objects.get_or_create(user=user)
    api = APIClient()
    api.credentials(HTTP_AUTHORIZATION=f"Token {token.key}")
    return api


def test_the_page_shows_state_step_and_polls_the_trajectory(people, running):
    a, s = running
    c = Client()
    c.force_login(people.engineer)
    page = c.get(f"/assessments/{a.pk}/live/0/").content.decode()
    assert 'id="plot-live"' in page and f"/assessments/{a.pk}/live/0.json" in page
    assert ">2<" in page and "running" in page and s.token in page  # step 2 of 601
    body = c.get(f"/assessments/{a.pk}/live/0.json?since=1").json()
    assert body["rows"] == [[1, 301.0, 11.0, 20.0, 51.0, {}]] and body["next"] == 2
    assert body["status"]["state"] == "running" and body["status"]["n_steps"] == 601
    assert "Live sessions" in c.get(f"/assessments/{a.pk}/").content.decode()

    viewer = Client()
    viewer.force_login(people.viewer)
    assert s.token not in viewer.get(f"/assessments/{a.pk}/live/0/").content.decode()
    outsider = Client()
    outsider.force_login(people.outsider)
    assert outsider.get(f"/assessments/{a.pk}/live/0/").status_code == 404


def test_engineers_get_the_session_tokens_viewers_do_not(people, running):
    a, s = running
    mine = api_for(people.engineer).get(f"/api/live-sessions/?assessment={a.pk}").json()
    (item,) = mine["results"]
    assert item["token"] == s.token and item["live"]["state"] == "running"
    assert item["urls"]["step"].endswith(f"/api/live/{s.pk}/step/")
    seen = api_for(people.viewer).get(f"/api/live-sessions/{s.pk}/").json()
    assert seen["token"] is None
    assert api_for(people.viewer).post(f"/api/live-sessions/{s.pk}/resume/").status_code == 403
    assert api_for(people.outsider).get(f"/api/live-sessions/{s.pk}/").status_code == 404
    # A running session cannot be resumed.
    assert api_for(people.engineer).post(f"/api/live-sessions/{s.pk}/resume/").status_code == 409


def test_the_controller_reads_with_its_session_token_only(people, running):
    a, s = running
    api = APIClient()
    assert api.get(f"/api/live/{s.pk}/observation/").status_code == 401
    user_token = Token.objects.create(user=people.engineer).key
    api.credentials(HTTP_AUTHORIZATION=f"Token {user_token}")
    assert api.get(f"/api/live/{s.pk}/observation/").status_code == 401
    api.credentials(HTTP_AUTHORIZATION=f"Bearer {s.token}")
    obs = api.get(f"/api/live/{s.pk}/observation/").json()
    assert (obs["step"], obs["y"], obs["state"], obs["u_prev"]) == (2, 12.0, "running", 51.0)
    status = api.get(f"/api/live/{s.pk}/").json()
    assert (status["state"], status["step"], status["info"]["start"]["u"]) == ("running", 2, 8.0)


def test_the_openapi_document_describes_the_live_endpoints(people):
    api = api_for(people.engineer)
    doc = api.get("/api/schema/?format=json").json()
    step = doc["paths"]["/api/live/{sid}/step/"]["post"]
    assert {"200", "400", "401", "409", "422"} <= set(step["responses"])
    assert step["security"] == [{"sessionToken": []}]
    assert doc["components"]["securitySchemes"]["sessionToken"]["scheme"] == "bearer"
    for path in ("/api/live/{sid}/", "/api/live/{sid}/observation/", "/api/live-sessions/"):
        assert path in doc["paths"]
