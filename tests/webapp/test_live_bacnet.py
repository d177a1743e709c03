"""A BACnet controller's live session in the web app: the session's task body drives the paced
loop on the plant's device in its sandbox, mirrored into the store, with the test's PI in a
process of its own on the loopback interface; its page shows the device and the trajectory."""

from __future__ import annotations

import pytest
from django.test import Client

from assessment import pipeline
from tests.assessment.configs import bacnet_config
from tests.bacnet_controller import free_udp_port, start_controller, stop
from webapp.assessments.models import Assessment, Status
from webapp.live import bacnet as livebacnet
from webapp.live import flow as liveflow
from webapp.live import store as livestore
from webapp.live.models import LiveSession, LiveState, ScenarioPart

pytestmark = [pytest.mark.redis, pytest.mark.slow]


def test_a_bacnet_session_runs_on_the_device_and_shows_on_its_page(people):
    port = free_udp_port()
    planned = pipeline.plan(bacnet_config(port, window=20.0, n=1))
    a = Assessment.objects.create(
        site=people.site_a,
        name="bacnet",
        config=planned["config"],
        resolved_config=planned["config"],
        plan=planned["scenarios"],
        n_scenarios=1,
        status=Status.RUNNING,
    )
    s = LiveSession.objects.create(assessment=a, index=0, token=liveflow.new_token())
    store = livestore.store()
    store.prepare(s.pk, 1, s.token, clear=True)
    controller = start_controller(port, free_udp_port())
    try:
        outcome = liveflow.run_session(a, s.pk, 1)
    finally:
        stop(controller)
        store.discard(s.pk)
    assert outcome is not None and outcome.state == "done", outcome and outcome.error
    s.refresh_from_db()
    assert s.state == LiveState.DONE and s.step == 21 and s.n_steps == 21
    assert len(liveflow.trajectory_rows(s)) == 21
    assert ScenarioPart.objects.filter(assessment=a, index=0, kind="tested").exists()
    # the endpoint is free again for the next session
    key = livebacnet.endpoint_key(planned["config"])
    assert store.claim(key, "next", 1.0)
    store.release(key, "next")

    c = Client()
    c.force_login(people.engineer)
    page = c.get(f"/assessments/{a.pk}/live/0/").content.decode()
    assert "The plant on BACnet/IP" in page and f"127.0.0.1:{port}" in page
    assert "analog-output 1" in page and s.token not in page.split("BACnet/IP")[1][:2000]
    assert "over BACnet" in c.get(f"/assessments/{a.pk}/").content.decode()


def test_one_session_at_a_time_holds_a_device_endpoint(db):
    store = livestore.store()
    key = f"bacnet:127.0.0.1:{free_udp_port()}"
    assert store.claim(key, "1:1", 5.0)
    assert store.claim(key, "1:1", 5.0)  # renewed by its holder
    assert not store.claim(key, "2:1", 5.0)
    waited = []
    config = {"controller": {"address": key.split(":")[1], "port": int(key.split(":")[2])}}
    assert not livebacnet.claim_endpoint(store, config, "2:1", lambda: waited.append(1) and False)
    store.release(key, "2:1")  # not its holder: nothing changes
    assert not store.claim(key, "2:1", 5.0)
    store.release(key, "1:1")
    assert store.claim(key, "2:1", 5.0)
    store.release(key, "2:1")
