"""Measured data in the web app: a trend uploaded, read and mapped; its measured steps with the
simulation's KPIs; before/after; a calibration run and stored as a model version; an
assessment on that version. Pages and API, with the site's permissions (another site's user
gets 404, a viewer cannot write)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.test import Client
from rest_framework.authtoken.models import Token
from rest_framework.test import APIClient

from assessment.measured import synthetic
from tests.assessment.test_measured import pump_loop_config, simulated_step, write_trend_csv
from tests.webapp.harness import fmu_bytes, make_system_model
from webapp.assessments import sources
from webapp.assessments.models import SystemModel
from webapp.measured import calibrations, trendfile
from webapp.measured.forms import goal_rows
from webapp.measured.models import Calibration, CalibrationStatus, Trend

HOURS = 4.0
STEP_OPTIONS = {"timezone": "Europe/Berlin", "step": 1.0, "max_gap": 60.0}
CAL_OPTIONS = {"timezone": "Europe/Berlin", "change_of_value": "valve"}
STEP_MAPPING = {
    "Sollwert": {"variable": "T_air_out", "unit": "degC"},
    "Ist": {"variable": "T_air_out", "unit": "degC"},
    "Pumpe": {"variable": "pump_speed", "unit": "%"},
}
CAL_MAPPING = {
    "pump": {"variable": "pump_speed", "unit": "%"},
    "valve": {"variable": "valve_position", "unit": "%"},
    "air in": {"variable": "T_air_in", "unit": "degC"},
    "air flow": {"variable": "V_air", "unit": "m3/h"},
    "supply": {"variable": "T_supply", "unit": "degC"},
    "air out": {"variable": "T_air_out", "unit": "degC"},
    "forward": {"variable": "T_f_out", "unit": "degC"},
    "flow": {"variable": "V_flow_primary", "unit": "m3/h"},
}


def calibration_request(problem: dict) -> dict:
    """The synthetic problem's goals, tuners, classes and validation as a web request."""
    config = copy.deepcopy(problem["config"])
    return {
        "name": "synthetic reheater",
        "parameters": config["parameters"],
        "warmup": config["warmup"],
        **{k: config[k] for k in ("goals", "tuners", "classes", "validation")},
    }


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The synthetic calibration trend (HOURS at 60 s) and two closed-loop step trends of the
    reheater's pump loop: tested (kp 6) and improved (kp 3) parameters."""
    folder = tmp_path_factory.mktemp("measured")
    problem = synthetic.reheater_problem(folder, hours=HOURS, step=60.0)
    out = {"problem": problem, "calibration": problem["trend"], "runs": {}}
    for name, kp in (("before", 6.0), ("after", 3.0)):
        result = simulated_step(pump_loop_config(kp=kp))
        path = folder / f"step_{name}.csv"
        write_trend_csv(path, result, r_before=292.15)
        out[name] = path
        out["runs"][name] = result
    return out


@pytest.fixture
def reheater(people):
    return make_system_model(
        people.site_a, people.engineer, name="Reheater", data=fmu_bytes("reheater")
    )


def upload(site, model, user, path, options) -> Trend:
    uploaded = SimpleUploadedFile(path.name, path.read_bytes())
    return trendfile.store_trend(
        site, model, "", uploaded, user, options=trendfile.options_of(options)
    )


def mapped(trend: Trend, mapping: dict) -> Trend:
    assert trendfile.mapping_issues(trend, mapping) == {}
    trend.mapping = mapping
    trend.save()
    return trend


def client_for(user) -> Client:
    c = Client()
    c.force_login(user)
    return c


def api_for(user) -> APIClient:
    token, _ = Token.objects.get_or_create(user=user)
    api = APIClient()
    api.credentials(HTTP_AUTHORIZATION=f"Token {token.key}")
    return api


def post_trend(api, site, model, data: bytes):
    return api.post(
        "/api/trends/",
        {"site": site.pk, "system_model": model.pk, "file": SimpleUploadedFile("t.csv", data)},
        format="multipart",
    )


# --------------------------------------------------------------------------- upload


def test_upload_page_stores_the_trend_and_shows_what_was_detected(people, reheater, files):
    c = client_for(people.engineer)
    path = files["calibration"]
    with path.open("rb") as fh:
        r = c.post(
            f"/measured/trends/upload/?site={people.site_a.pk}",
            {
                "site": people.site_a.pk,
                "system_model": reheater.pk,
                "file": fh,
                "timezone": "Europe/Berlin",
                "step": "60",
                "max_gap": "900",
                "change_of_value": "valve",
            },
        )
    assert r.status_code == 302, r.content.decode()[-2000:]
    trend = Trend.objects.get()
    assert r["Location"] == f"/measured/trends/{trend.pk}/"
    d = trend.detected
    assert (d["separator"], d["decimal"], d["time_column"]) == ("semicolon", "comma", "Zeit")
    assert d["time_format"] == "local time in Europe/Berlin"
    assert d["points"][0] == {"name": "pump", "unit": "%"}
    # The writer leaves out two stretches of 45 min: both are cut out and shown.
    assert len(d["gaps"]) == 2
    # The trend starts at 24 Oct 22:00 UTC: the end of DST (25 Oct 01:00 UTC) is inside.
    assert any("repeats when daylight saving time ends" in n for n in d["notes"])
    page = c.get(r["Location"]).content.decode()
    assert "semicolon" in page and "local time in Europe/Berlin" in page and "repeats" in page
    # The bytes are in the database, as every upload's.
    assert trendfile.local_file(trend).read_bytes() == path.read_bytes()


BAD = {
    "no time column": ("a;b\nx;1\ny;2\n", "no time column"),
    "bad date": ("time;v\n2026-01-01T00:00:00+00:00;1\nyesterday;2\n", "line 3, time column"),
    "not numeric": ("time;v\n0;1\n60;abc\n", "line 3, column 2: not a number"),
    "empty": ("time;v\n", "no data rows"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_file_gets_one_clear_message(people, reheater, case):
    text, expected = BAD[case]
    c = client_for(people.engineer)
    r = c.post(
        f"/measured/trends/upload/?site={people.site_a.pk}",
        {
            "site": people.site_a.pk,
            "system_model": reheater.pk,
            "file": SimpleUploadedFile("bad.csv", text.encode()),
            "step": "60",
            "max_gap": "900",
        },
    )
    assert r.status_code == 200
    errors = r.context["form"].errors["file"]
    assert len(errors) == 1 and expected in errors[0], errors
    assert not Trend.objects.exists()
    r = post_trend(api_for(people.engineer), people.site_a, reheater, text.encode())
    assert r.status_code == 400 and expected in r.json()["file"][0]


def test_a_unit_that_does_not_convert_is_refused_with_the_point_named(people, reheater, files):
    trend = upload(people.site_a, reheater, people.engineer, files["calibration"], CAL_OPTIONS)
    issues = trendfile.mapping_issues(trend, {"air in": {"variable": "pump_speed", "unit": "degC"}})
    assert list(issues) == ["air in"]
    assert "air in" in issues["air in"] and "does not convert" in issues["air in"]
    r = api_for(people.engineer).put(
        f"/api/trends/{trend.pk}/mapping/",
        {"mapping": {"air in": {"variable": "pump_speed", "unit": "degC"}}},
        format="json",
    )
    assert r.status_code == 400 and "does not convert" in r.json()["mapping"]["air in"]
    trend.refresh_from_db()
    assert trend.mapping == {}


def test_viewer_cannot_upload_or_map_and_outsider_sees_nothing(people, reheater, files):
    trend = upload(people.site_a, reheater, people.engineer, files["calibration"], CAL_OPTIONS)
    viewer, outsider = client_for(people.viewer), client_for(people.outsider)
    assert viewer.get(f"/measured/trends/upload/?site={people.site_a.pk}").status_code == 403
    assert viewer.get(f"/measured/trends/{trend.pk}/").status_code == 200
    assert viewer.post(f"/measured/trends/{trend.pk}/mapping/", {}).status_code == 403
    assert viewer.get(f"/measured/trends/{trend.pk}/calibrate/").status_code == 403
    for url in ("", "steps/", "calibrate/"):
        assert outsider.get(f"/measured/trends/{trend.pk}/{url}").status_code == 404
    assert outsider.post(f"/measured/trends/{trend.pk}/mapping/", {}).status_code == 404
    assert outsider.get(f"/measured/trends/upload/?site={people.site_a.pk}").status_code == 404
    assert b"Reheater" not in outsider.get("/measured/").content
    api_v, api_o = api_for(people.viewer), api_for(people.outsider)
    assert api_v.get(f"/api/trends/{trend.pk}/").status_code == 200
    body = {"mapping": CAL_MAPPING}
    assert api_v.put(f"/api/trends/{trend.pk}/mapping/", body, format="json").status_code == 403
    assert api_o.get(f"/api/trends/{trend.pk}/").status_code == 404
    assert api_o.put(f"/api/trends/{trend.pk}/mapping/", body, format="json").status_code == 404
    assert api_o.get("/api/trends/").json()["results"] == []
    data = files["calibration"].read_bytes()
    assert post_trend(api_v, people.site_a, reheater, data).status_code == 403
    r = post_trend(api_o, people.site_a, reheater, data)
    assert r.status_code == 400 and "site" in r.json()


def test_mapping_page_stores_the_mapping_and_converts_units(people, reheater, files):
    trend = upload(people.site_a, reheater, people.engineer, files["calibration"], CAL_OPTIONS)
    names = trend.points()
    post = {}
    for point, entry in CAL_MAPPING.items():
        i = names.index(point)
        post[f"var-{i}"], post[f"unit-{i}"] = entry["variable"], entry["unit"]
    r = client_for(people.engineer).post(f"/measured/trends/{trend.pk}/mapping/", post)
    assert r.status_code == 302
    trend.refresh_from_db()
    assert trend.mapping == CAL_MAPPING
    series = trendfile.mapped_series(trend)
    # degC in the file, K in the model description; m3/h against m3/s.
    inputs = files["problem"]["inputs"]
    first = int(series.valid.argmax())
    assert series.values["air in"][first] == pytest.approx(inputs["T_air_in"][first], abs=1e-3)
    assert series.values["air flow"][first] == pytest.approx(inputs["V_air"][first], rel=1e-3)


# --------------------------------------------------------------------------- steps


def step_trend(people, reheater, files, which: str) -> Trend:
    trend = upload(people.site_a, reheater, people.engineer, files[which], STEP_OPTIONS)
    return mapped(trend, STEP_MAPPING)


LOOP = {"r": "Sollwert", "y": "Ist", "u": "Pumpe", "window": 1800, "min_size": 0.5}


def test_steps_page_gives_the_simulated_kpis(people, reheater, files):
    trend = step_trend(people, reheater, files, "before")
    r = client_for(people.viewer).get(f"/measured/trends/{trend.pk}/steps/", LOOP)
    assert r.status_code == 200
    found = r.context["steps"]
    assert len(found) == 1 and found[0]["status"] == "ok"
    # The same KPIs as the simulation that made the trend (within 1 %).
    expected = files["runs"]["before"]["tested"]["kpis"]
    for name in ("iae", "itae", "ise", "rise_time", "settling_time", "overshoot"):
        if expected.get(name):
            assert found[0]["kpis"][name] == pytest.approx(expected[name], rel=0.01), name
    page = r.content.decode()
    assert 'id="plot-step-0"' in page and 'id="fig-step-0"' in page


def test_before_after_gives_the_improvement_of_every_kpi(people, reheater, files):
    before = step_trend(people, reheater, files, "before")
    after = step_trend(people, reheater, files, "after")
    r = api_for(people.viewer).get(f"/api/trends/{before.pk}/steps/", {**LOOP, "compare": after.pk})
    assert r.status_code == 200, r.json()
    rows = {row["name"]: row for row in r.json()["comparison"]}
    kb = files["runs"]["before"]["tested"]["kpis"]["itae"]
    ka = files["runs"]["after"]["tested"]["kpis"]["itae"]
    assert rows["itae"]["improvement"] == pytest.approx(1 - ka / kb, rel=0.02)
    page = client_for(people.viewer).get(
        f"/measured/trends/{before.pk}/steps/", {**LOOP, "compare": after.pk}
    )
    assert 'id="compare-table"' in page.content.decode()
    # Another site's trend is no "after".
    other = upload(
        people.site_b,
        make_system_model(people.site_b, people.outsider, data=fmu_bytes("reheater")),
        people.outsider,
        files["after"],
        STEP_OPTIONS,
    )
    r = api_for(people.viewer).get(f"/api/trends/{before.pk}/steps/", {**LOOP, "compare": other.pk})
    assert r.status_code == 400


def test_steps_with_a_point_not_in_the_trend_say_which(people, reheater, files):
    trend = step_trend(people, reheater, files, "before")
    r = api_for(people.viewer).get(f"/api/trends/{trend.pk}/steps/", {**LOOP, "y": "nope"})
    assert r.status_code == 400 and "y: 'nope'" in r.json()["detail"]


# --------------------------------------------------------------------------- calibration


def test_calibration_request_problems_come_at_their_pointers(people, reheater, files):
    trend = mapped(
        upload(people.site_a, reheater, people.engineer, files["calibration"], CAL_OPTIONS),
        CAL_MAPPING,
    )
    request = calibration_request(files["problem"])
    request["tuners"][0] = {"name": "T_air_out", "bounds": [1, 2]}
    issues = calibrations.check(trend, request)
    # The tuner is an output, and the class that names V_flow_max names no tuner now.
    assert [i.pointer for i in issues] == ["/tuners/0/name", "/classes/0/tuners/0"]
    r = api_for(people.engineer).post(
        "/api/calibrations/", {"trend": trend.pk, "request": request}, format="json"
    )
    assert r.status_code == 400 and r.json()["request"][0]["pointer"] == "/tuners/0/name"
    good = {"trend": trend.pk, "request": calibration_request(files["problem"])}
    assert api_for(people.viewer).post("/api/calibrations/", good, format="json").status_code == 403
    r = api_for(people.outsider).post("/api/calibrations/", good, format="json")
    assert r.status_code == 400 and "trend" in r.json()  # another site's trend does not exist
    assert not Calibration.objects.exists()


def test_calibration_runs_recovers_and_becomes_a_model_version(
    people, reheater, files, django_capture_on_commit_callbacks
):
    trend = mapped(
        upload(people.site_a, reheater, people.engineer, files["calibration"], CAL_OPTIONS),
        CAL_MAPPING,
    )
    api = api_for(people.engineer)
    request = calibration_request(files["problem"])
    # Queued on commit; this test runs it in its own process (the worker test runs it there).
    with django_capture_on_commit_callbacks(execute=False):
        r = api.post("/api/calibrations/", {"trend": trend.pk, "request": request}, format="json")
    assert r.status_code == 201, r.json()
    pk = r.json()["id"]
    assert api.get(f"/api/calibrations/{pk}/result/").status_code == 409
    calibrations.run(pk)
    c = Calibration.objects.get(pk=pk)
    assert c.status == CalibrationStatus.DONE, c.error
    progress = api.get(f"/api/calibrations/{pk}/progress/").json()
    assert progress["percent"] == 100.0 and progress["status"] == "done"
    result = api.get(f"/api/calibrations/{pk}/result/").json()
    true = files["problem"]["true"]
    for row in result["recovery"]:
        if row["identifiable"]:
            assert row["value"] == pytest.approx(true[row["name"]], rel=0.05), row
        else:
            assert row["reason"]
    assert result["nrmse"]["validation"] and result["screening_ranking"]
    assert "/" not in result["config"]["fmu"]  # no server path in what a client sees

    page = client_for(people.viewer).get(f"/measured/calibrations/{pk}/").content.decode()
    for part in ('id="recovery-table"', 'id="nrmse-table"', 'id="screening-table"', 'id="fig-fit"'):
        assert part in page, part
    assert 'id="store-version"' not in page  # a viewer stores nothing

    assert api_for(people.viewer).post(f"/api/calibrations/{pk}/version/").status_code == 403
    assert api_for(people.outsider).post(f"/api/calibrations/{pk}/version/").status_code == 404
    assert api_for(people.outsider).get(f"/api/calibrations/{pk}/").status_code == 404
    assert api_for(people.outsider).get(f"/api/calibrations/{pk}/result/").status_code == 404
    outsider = client_for(people.outsider)
    for url in ("", "progress.json"):
        assert outsider.get(f"/measured/calibrations/{pk}/{url}").status_code == 404
    assert outsider.post(f"/measured/calibrations/{pk}/version/").status_code == 404
    assert (
        client_for(people.viewer).post(f"/measured/calibrations/{pk}/version/").status_code == 403
    )
    r = api.post(f"/api/calibrations/{pk}/version/")
    assert r.status_code == 201, r.json()
    v = r.json()
    assert (v["version"], v["parent"], v["calibration"]) == (2, reheater.pk, pk)
    values = {n: p["value"] for n, p in result["parameters"].items()}
    # the parameters held during the calibration are part of the fitted model
    assert request["parameters"] == {"pump_control": 0, "valve_control": 0}
    assert v["parameters"] == {**request["parameters"], **values}
    # Stored once: the page's button gives the same version.
    client_for(people.engineer).post(f"/measured/calibrations/{pk}/version/")
    assert SystemModel.objects.filter(parent=reheater).count() == 1
    assert [m["id"] for m in api.get("/api/model-versions/").json()["results"]] == [v["id"]]
    assert api_for(people.outsider).get("/api/model-versions/").json()["results"] == []

    # An assessment on the version runs the same FMU with the calibrated start values.
    version = SystemModel.objects.get(pk=v["id"])
    assert version.sha256 == reheater.sha256
    config = {"system": {"type": "reheater-pump-loop", "parameters": {"pump_control": 0}}}
    engine = sources.engine_config(config, site_id=people.site_a.pk, system_model=version)
    assert engine["system"]["parameters"] == {**request["parameters"], **values, "pump_control": 0}
    page = (
        client_for(people.engineer)
        .get(f"/assessments/new/?site={people.site_a.pk}")
        .content.decode()
    )
    assert "Reheater v2 (model version 2)" in page


def test_calibration_page_starts_one_from_the_form(
    people, reheater, files, django_capture_on_commit_callbacks
):
    trend = mapped(
        upload(people.site_a, reheater, people.engineer, files["calibration"], CAL_OPTIONS),
        CAL_MAPPING,
    )
    post = {
        "name": "two tuners",
        "tuner-0": "V_flow_max",
        "low-0": "3e-4",
        "high-0": "1e-3",
        "tuner-1": "Q_nom",
        "low-1": "25000",
        "high-1": "70000",
        "class-0": "hydraulics",
        "class-start-0": "0",
        "class-stop-0": "2",
        "class-tuners-0": "V_flow_max",
        "class-goals-0": "flow",
        "validation-start": "2",
        "validation-stop": "4",
        "held": "pump_control=0, valve_control=0",
        "warmup": "1800",
        "max_evaluations": "50",
        "method": "least_squares",
    }
    for g in goal_rows(trend):
        post[f"goal-{g['index']}"] = "1"
        post[f"weight-{g['index']}"] = "1"
    c = client_for(people.engineer)
    with django_capture_on_commit_callbacks(execute=False):
        r = c.post(f"/measured/trends/{trend.pk}/calibrate/", post)
    assert r.status_code == 302, r.context and r.context["issues"]
    calibration = Calibration.objects.get()
    req = calibration.request
    assert req["classes"] == [
        {
            "name": "hydraulics",
            "start": 0.0,
            "stop": 7200.0,
            "tuners": ["V_flow_max"],
            "goals": ["flow"],
        }
    ]
    assert req["validation"] == {"start": 7200.0, "stop": 14400.0}
    assert req["parameters"] == {"pump_control": 0.0, "valve_control": 0.0}
    assert [t["name"] for t in req["tuners"]] == ["V_flow_max", "Q_nom"]
    page = c.get(f"/measured/calibrations/{calibration.pk}/").content.decode()
    assert 'id="calibration-bar"' in page and 'data-active="1"' in page
    # A bad bound is named, nothing is started.
    post["low-1"] = "many"
    r = c.post(f"/measured/trends/{trend.pk}/calibrate/", post)
    assert r.status_code == 200 and any("low-1" in i for i in r.context["issues"])


def test_the_openapi_document_has_every_measured_endpoint(people):
    r = api_for(people.viewer).get("/api/schema/")
    assert r.status_code == 200
    paths = r.json()["paths"]
    for path in (
        "/api/trends/",
        "/api/trends/{id}/mapping/",
        "/api/trends/{id}/steps/",
        "/api/calibrations/",
        "/api/calibrations/{id}/progress/",
        "/api/calibrations/{id}/result/",
        "/api/calibrations/{id}/version/",
        "/api/model-versions/",
    ):
        assert path in paths, path


def test_results_are_stored_as_plain_json():
    value = {"a": np.float64("nan"), "b": [np.int64(3), float("inf")], "c": np.float32(0.5)}
    assert calibrations.json_ready(value) == {"a": None, "b": [3, None], "c": 0.5}
