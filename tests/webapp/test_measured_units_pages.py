"""The trend pages with a real BMS export: the setpoint without an FMU variable stays in its own
unit and is compared with y in one unit; errors name the uploaded file; decimal mark and
separator are settable; a point logged on change of value is proposed and declared."""

from __future__ import annotations

import json

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile

from assessment.advice import kpi
from assessment.measured.steps import assess_steps
from assessment.measured.trends import read_trend, resample
from tests.assessment.test_measured import pump_loop_config, simulated_step
from tests.assessment.test_measured_units import _english, _german, _loop
from tests.webapp.test_measured import client_for, reheater  # noqa: F401 - a fixture
from webapp.measured import trendfile
from webapp.measured.models import Trend

LOOP = {"r": "Sollwert", "y": "Zuluft", "u": "Pumpe", "window": 1800, "min_size": 0.5}
#: The setpoint has no FMU variable: only its unit is confirmed.
MAPPING = {
    "Sollwert": {"variable": "", "unit": "degC"},
    "Zuluft": {"variable": "T_air_out", "unit": "degC"},
    "Pumpe": {"variable": "pump_speed", "unit": "%"},
}


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    loop = _loop(simulated_step(pump_loop_config()))
    folder = tmp_path_factory.mktemp("pages")
    german, english = folder / "Lueftung_DE.csv", folder / "ahu_en.csv"
    german.write_text(_german(loop), encoding="cp1252")
    english.write_text(_english(loop), encoding="utf-8")
    return {"de": german, "en": english}


def post_upload(c, people, model, name: str, data: bytes, **fields):
    return c.post(
        f"/measured/trends/upload/?site={people.site_a.pk}",
        {
            "site": people.site_a.pk,
            "system_model": model.pk,
            "file": SimpleUploadedFile(name, data),
            "timezone": "Europe/Berlin",
            "step": "1",
            "max_gap": "60",
            **fields,
        },
    )


def test_an_upload_error_names_the_uploaded_file_not_a_temporary_one(people, reheater):  # noqa: F811
    c = client_for(people.engineer)
    r = post_upload(c, people, reheater, "Lüftung 3.csv", b"time;v\n0;1\n60;abc\n")
    (error,) = r.context["form"].errors["file"]
    assert error.startswith("Lüftung 3.csv: line 3, column 2: not a number"), error
    assert "tmp" not in error


def test_the_decimal_mark_and_separator_can_be_set_on_the_upload_page(people, reheater):  # noqa: F811
    c = client_for(people.engineer)
    data = b"Zeit;P [kW]\n0;7.500\n60;12.250\n"
    r = post_upload(c, people, reheater, "p.csv", data)
    assert "give the file's decimal mark" in r.context["form"].errors["file"][0]
    r = post_upload(c, people, reheater, "p.csv", data, decimal=",", separator=";")
    assert r.status_code == 302, r.context["form"].errors
    trend = Trend.objects.get()
    assert trend.detected["decimal"] == "comma" and trend.options["decimal"] == ","
    assert any("thousands grouping" in n for n in trend.detected["notes"])


def test_a_point_logged_on_change_of_value_is_proposed_and_declared(people, reheater, exports):  # noqa: F811
    c = client_for(people.engineer)
    r = post_upload(c, people, reheater, exports["de"].name, exports["de"].read_bytes())
    assert r.status_code == 302, r.context["form"].errors
    trend = Trend.objects.get()
    assert trend.detected["encoding"] == "cp1252"
    assert trend.detected["gaps"], "the valve's silences are gaps until it is declared"
    (proposed,) = trend.detected["change_of_value_proposed"]
    assert proposed["point"] == "Ventil" and proposed["silences"] > 1
    page = c.get(f"/measured/trends/{trend.pk}/").content.decode()
    assert 'id="cov-proposal"' in page and 'id="declare-cov"' in page
    r = c.post(f"/measured/trends/{trend.pk}/options/", {"change_of_value": "Ventil"})
    assert r.status_code == 302
    trend.refresh_from_db()
    assert trend.options["change_of_value"] == ["Ventil"]
    assert trend.detected["gaps"] == [] and trend.detected["change_of_value_proposed"] == []
    viewer = client_for(people.viewer).post(
        f"/measured/trends/{trend.pk}/options/", {"change_of_value": ""}
    )
    assert viewer.status_code in (403, 404)


def test_steps_of_a_degc_setpoint_without_a_variable_are_those_of_the_k_trend(
    people,
    reheater,  # noqa: F811
    exports,
):
    c = client_for(people.engineer)
    post_upload(c, people, reheater, "de.csv", exports["de"].read_bytes(), change_of_value="Ventil")
    trend = Trend.objects.get()
    post = {}
    names = trend.points()
    for point, entry in MAPPING.items():
        i = names.index(point)
        post[f"var-{i}"], post[f"unit-{i}"] = entry["variable"], entry["unit"]
    assert c.post(f"/measured/trends/{trend.pk}/mapping/", post).status_code == 302
    trend.refresh_from_db()
    assert trend.mapping["Sollwert"] == {"variable": "", "unit": "degC"}
    r = c.get(f"/measured/trends/{trend.pk}/steps/", LOOP)
    assert r.status_code == 200 and r.context["error"] is None, r.context["error"]
    (got,) = r.context["steps"]
    assert (got["unit"], got["difference_unit"]) == ("degC", "K")
    assert got["r_before"] == pytest.approx(19.0, abs=1e-6)
    # The same trend in K, read and assessed by the engine alone.
    series = resample(read_trend(exports["en"]), step=1.0, max_gap=60.0)
    (want,) = assess_steps(series, r="setpoint", y="supply air", u="pump", window=1800.0)
    for name in kpi.ALL_NAMES:
        assert got["kpis"][name] == pytest.approx(want["kpis"][name], rel=1e-4, abs=1e-9), name
    page = r.content.decode()
    assert "From (degC)" in page and "ITAE (K·s²)" in page
    figure = json.loads(r.context["figures"][0])
    setpoint, supply = (trace["y"] for trace in figure["data"][:2])
    assert 18.9 < min(setpoint + supply) and max(setpoint + supply) < 25.0  # both in degC
    assert trendfile.user_unit(trend, "Zuluft") == "degC"


def test_the_api_upload_takes_the_reading_options(people, reheater):  # noqa: F811
    from tests.webapp.test_measured import api_for

    data = b"time,y\n0,7.500\n60,7.500\n30,8.000\n"
    body = {"site": people.site_a.pk, "system_model": reheater.pk, "step": 30, "max_gap": 120}
    api = api_for(people.engineer)
    r = api.post(
        "/api/trends/", {**body, "file": SimpleUploadedFile("t.csv", data)}, format="multipart"
    )
    assert r.status_code == 400
    assert r.json()["file"][0].startswith("t.csv: line 4") and "sort" in r.json()["file"][0]
    r = api.post(
        "/api/trends/",
        {
            **body,
            "order": "sort",
            "duplicates": "refuse",
            "file": SimpleUploadedFile("t.csv", data),
        },
        format="multipart",
    )
    assert r.status_code == 201, r.json()
    assert any("sorted by time" in n for n in r.json()["detected"]["notes"])
