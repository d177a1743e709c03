"""Steps marked by the user and the replay of a measured step on the model, in the pages and the
API: the synthetic plant's step test (``assessment.measured.synthetic.step_test``) as an uploaded trend,
against the engine's ``assess_steps`` and ``replay_step`` called on the same file read by the
engine itself; bad input names its field; another site's user gets 404, a viewer may replay
(nothing is stored). A replay runs in a real worker (the web process answers 202 until it has)."""

from __future__ import annotations

import pytest

from assessment.measured import synthetic
from assessment.measured.replay import replay_step
from assessment.measured.steps import assess_steps
from assessment.measured.trends import read_trend, resample
from tests.webapp.harness import Worker, fmu_bytes, make_system_model, purge_queue, wait_for
from tests.webapp.test_measured import api_for, client_for, mapped, upload
from webapp.measured.models import Calibration, Trend

OPTIONS = {"timezone": "Europe/Berlin", "step": 1.0, "max_gap": 60.0}
P = synthetic.STEP_POINTS
MAPPING = {
    P["r"]: {"variable": "T_air_out", "unit": "degC"},
    P["y"]: {"variable": "T_air_out", "unit": "degC"},
    P["u"]: {"variable": "pump_speed", "unit": "%"},
    P["T_air_in"]: {"variable": "T_air_in", "unit": "degC"},
}
LOOP = {"r": P["r"], "y": P["y"], "u": P["u"], "window": 1800}
CONTROLLER = {"kp": 6, "ti": 200, "td": 0}


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """The step test and its file as the engine reads it (not through the web app)."""
    out = synthetic.step_test(tmp_path_factory.mktemp("replay"))
    trend = read_trend(
        out["trend"],
        timezone="Europe/Berlin",
        target_units={P["r"]: "K", P["y"]: "K", P["u"]: "%", P["T_air_in"]: "K"},
    )
    out["series"] = resample(trend, step=1.0, max_gap=60.0)
    return out


@pytest.fixture
def trend(people, made) -> Trend:
    """The step test uploaded on the true plant's model version (the reheater FMU with the
    changed parameters as its values)."""
    model = make_system_model(people.site_a, people.engineer, data=fmu_bytes("reheater"))
    model.parameters = dict(made["true"])
    model.save()
    return mapped(upload(people.site_a, model, people.engineer, made["trend"], OPTIONS), MAPPING)


@pytest.fixture
def trend_tx(people_tx, made) -> Trend:
    """The same trend, committed, for a worker to read."""
    model = make_system_model(people_tx.site_a, people_tx.engineer, data=fmu_bytes("reheater"))
    model.parameters = dict(made["true"])
    model.save()
    return mapped(
        upload(people_tx.site_a, model, people_tx.engineer, made["trend"], OPTIONS), MAPPING
    )


@pytest.fixture(scope="module")
def worker(django_db_setup, django_db_blocker):
    purge_queue()
    w = Worker(concurrency=1).start()
    yield w
    w.stop()


def replayed(get, url: str, query: dict, *, timeout: float = 120.0):
    """The answer to ``url`` once the worker has replayed (202 until then)."""

    def answer():
        r = get(url, query)
        return None if r.status_code == 202 else r

    return wait_for(answer, timeout=timeout, interval=0.3, what=f"the replay of {url}")


def engine_steps(made, hours):
    series = made["series"]
    times = [float(series.t[0]) + 3600.0 * h for h in hours]
    return assess_steps(series, window=1800.0, steps=times, **{k: LOOP[k] for k in "ryu"})


# --------------------------------------------------------------------------- marked steps


def test_marked_steps_give_the_engines_kpis_on_the_page_and_in_the_api(people, trend, made):
    # 300 s of steady state before the step: 0.05 h is inside it, 300 s is the step itself.
    hours = [0.05, 300 / 3600, 0.5]
    expected = engine_steps(made, hours)
    assert len(expected) == 3 and expected[1]["t_step"] == pytest.approx(made["t_step"])
    text = ", ".join(repr(h) for h in hours)
    r = client_for(people.viewer).get(
        f"/measured/trends/{trend.pk}/steps/", {**LOOP, "steps": text}
    )
    assert r.status_code == 200 and r.context["error"] is None
    found = r.context["steps"]
    assert [s["t_step"] for s in found] == pytest.approx([s["t_step"] for s in expected])
    for got, want in zip(found, expected, strict=True):
        assert got["status"] == want["status"]
        for name, value in want["kpis"].items():
            if value is None:  # e.g. no overshoot at a mark where r does not change
                assert got["kpis"][name] is None, name
            else:
                assert got["kpis"][name] == pytest.approx(value, rel=1e-9, abs=1e-12), name
    assert 'id="steps"' in r.content.decode()
    api = api_for(people.viewer)
    r = api.get(f"/api/trends/{trend.pk}/steps/", {**LOOP, "steps": text})
    assert r.status_code == 200, r.json()
    assert r.json()["loop"]["steps"] == pytest.approx(hours)
    got = r.json()["steps"]
    assert [s["kpis"]["itae"] for s in got] == pytest.approx(
        [s["kpis"]["itae"] for s in expected], rel=1e-9
    )
    # Without marks the engine's own step finding is kept: the one real step.
    (only,) = (
        client_for(people.viewer).get(f"/measured/trends/{trend.pk}/steps/", LOOP).context["steps"]
    )
    assert only["t_step"] == pytest.approx(made["t_step"])


BAD_STEPS = {
    "1, abc": "steps: 'abc' is not a time in h",
    "-1": "steps: '-1' is not a time in h",
    "0.5, 0.2": "steps: the marked times must increase",
    "9": "steps: 9 h is after the trend's last sample",
}


@pytest.mark.parametrize("text", sorted(BAD_STEPS))
def test_a_bad_marked_time_names_the_field(people, trend, text):
    r = client_for(people.viewer).get(
        f"/measured/trends/{trend.pk}/steps/", {**LOOP, "steps": text}
    )
    assert r.status_code == 200
    assert BAD_STEPS[text] in r.context["error"]
    assert 'id="steps-error"' in r.content.decode()
    r = api_for(people.viewer).get(f"/api/trends/{trend.pk}/steps/", {**LOOP, "steps": text})
    assert r.status_code == 400 and BAD_STEPS[text] in r.json()["detail"]


def test_the_steps_parameter_is_in_the_openapi_document(people):
    r = api_for(people.viewer).get("/api/schema/?format=json")
    assert r.status_code == 200
    paths = r.json()["paths"]
    steps = {p["name"] for p in paths["/api/trends/{id}/steps/"]["get"]["parameters"]}
    assert "steps" in steps
    replay = {p["name"] for p in paths["/api/trends/{id}/replay/"]["get"]["parameters"]}
    assert {"step", "kp", "ti", "td", "system_type", "r", "y", "u"} <= replay


# --------------------------------------------------------------------------- replay


@pytest.fixture(scope="module")
def engine_replay(made):
    """The engine's replay of the measured step: the step test's own config (the bundled
    reheater with the true parameters, its PI) and the measured air inlet temperature; y in
    degC, the unit of the log, as the page shows it."""
    series = made["series"]
    (step,) = assess_steps(series, window=1800.0, unit="degC", **{k: LOOP[k] for k in "ryu"})
    return replay_step(
        made["config"],
        series,
        step,
        disturbances={"T_air_in": P["T_air_in"]},
        **{k: LOOP[k] for k in "ryu"},
    )


@pytest.mark.redis
def test_replay_gives_the_engines_nrmse_on_the_page_and_in_the_api(
    people_tx, trend_tx, made, engine_replay, worker
):
    steps_page = client_for(people_tx.viewer).get(
        f"/measured/trends/{trend_tx.pk}/steps/", {**LOOP, **CONTROLLER}
    )
    assert 'id="replay-0"' in steps_page.content.decode()
    url = f"/measured/trends/{trend_tx.pk}/steps/replay/"
    query = {**LOOP, **CONTROLLER, "step": 0}
    first = client_for(people_tx.viewer).get(url, query)
    assert first.status_code == 202 and 'id="replay-running"' in first.content.decode()
    r = replayed(client_for(people_tx.viewer).get, url, query)
    assert r.status_code == 200, r.context["error"]
    result = r.context["result"]
    assert result["disturbances"] == {"T_air_in": P["T_air_in"]}
    assert result["nrmse_y"] == pytest.approx(engine_replay["nrmse_y"], rel=1e-6)
    # The true plant under its own controller: at the noise floor of 0.1 K on a 5.4 K step.
    assert result["nrmse_y"] < 0.05
    page = r.content.decode()
    assert 'id="plot-replay"' in page and 'id="fig-replay"' in page and 'id="replay-nrmse"' in page
    r = replayed(api_for(people_tx.viewer).get, f"/api/trends/{trend_tx.pk}/replay/", query)
    assert r.status_code == 200, r.json()
    body = r.json()
    assert body["nrmse_y"] == pytest.approx(engine_replay["nrmse_y"], rel=1e-6)
    assert body["simulated"]["y"] == pytest.approx(engine_replay["simulated"]["y"], rel=1e-9)
    assert len(body["t"]) == len(body["measured"]["y"]) == 1801


@pytest.mark.redis
def test_a_different_controller_does_not_fit(people_tx, trend_tx, engine_replay, worker):
    r = replayed(
        api_for(people_tx.viewer).get,
        f"/api/trends/{trend_tx.pk}/replay/",
        {**LOOP, "kp": 1.2, "ti": 130, "step": 0},
    )
    assert r.status_code == 200, r.json()
    assert r.json()["nrmse_y"] > 3 * engine_replay["nrmse_y"]


BAD_REPLAY = {
    "kp": ({"ti": 200, "step": 0}, "kp: give the controller's kp"),
    "ti": ({**CONTROLLER, "ti": -5, "step": 0}, "ti must be > 0"),
    "step": ({**CONTROLLER, "step": 3}, "step: there is no step 3"),
    "system_type": ({**CONTROLLER, "step": 0, "system_type": "boiler"}, "system_type: 'boiler'"),
}


@pytest.mark.parametrize("field", sorted(BAD_REPLAY))
def test_bad_replay_input_names_the_field(people, trend, field):
    query, expected = BAD_REPLAY[field]
    r = client_for(people.viewer).get(
        f"/measured/trends/{trend.pk}/steps/replay/", {**LOOP, **query}
    )
    assert r.status_code == 400 and expected in r.context["error"]
    assert 'id="replay-error"' in r.content.decode()
    if field == "kp":  # the API requires kp by its serializer
        expected = "kp"
    r = api_for(people.viewer).get(f"/api/trends/{trend.pk}/replay/", {**LOOP, **query})
    assert r.status_code == 400 and expected in str(r.json())


@pytest.mark.redis
def test_another_sites_user_gets_404_and_a_viewers_replay_stores_nothing(
    people_tx, trend_tx, worker
):
    query = {**LOOP, **CONTROLLER, "step": 0}
    outsider = client_for(people_tx.outsider)
    assert outsider.get(f"/measured/trends/{trend_tx.pk}/steps/replay/", query).status_code == 404
    assert outsider.get(f"/measured/trends/{trend_tx.pk}/steps/", query).status_code == 404
    api_o = api_for(people_tx.outsider)
    assert api_o.get(f"/api/trends/{trend_tx.pk}/replay/", query).status_code == 404
    assert api_o.get(f"/api/trends/{trend_tx.pk}/steps/", query).status_code == 404
    before = (Trend.objects.count(), Calibration.objects.count(), trend_tx.mapping)
    url = f"/api/trends/{trend_tx.pk}/replay/"
    assert replayed(api_for(people_tx.viewer).get, url, query).status_code == 200
    trend_tx.refresh_from_db()
    assert (Trend.objects.count(), Calibration.objects.count(), trend_tx.mapping) == before
