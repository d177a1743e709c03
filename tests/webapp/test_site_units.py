"""A site's default temperature unit: shown and set on the site's page, proposed on a trend's
upload (page and API), kept by the trend, given on mapping to a point mapped to a temperature
whose column names no unit, and to a setpoint without one beside it: a degC export without
units in its header gives the step KPIs of the same trend in K."""

from __future__ import annotations

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile

from assessment.advice import kpi
from assessment.measured.steps import assess_steps
from assessment.measured.trends import read_trend, resample
from tests.assessment.test_measured import pump_loop_config, simulated_step
from tests.assessment.test_measured_units import _english, _german, _loop
from tests.webapp.harness import fmu_bytes, make_system_model
from tests.webapp.test_measured import api_for, client_for
from webapp.measured.models import Trend
from webapp.sites.models import Site

STEPS = {"r": "Sollwert", "y": "Zuluft", "u": "Pumpe", "window": "1800"}


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """The degC step test with no unit in its header, and the steps of the same trend in K."""
    loop = _loop(simulated_step(pump_loop_config()))
    folder = tmp_path_factory.mktemp("units")
    bare = _german(loop).replace(" [°C]", "").replace(" [%]", "")
    assert bare.splitlines()[0] == "Zeit;Sollwert;Zuluft;Pumpe;Ventil"
    english = folder / "ahu_K.csv"
    english.write_text(_english(loop), encoding="utf-8")
    series = resample(read_trend(english), step=1.0, max_gap=60.0)
    (want,) = assess_steps(series, r="setpoint", y="supply air", u="pump", window=1800.0)
    return {"bytes": bare.encode("cp1252"), "steps": want}


@pytest.fixture
def reheater(people):
    return make_system_model(
        people.site_a, people.engineer, name="Reheater", data=fmu_bytes("reheater")
    )


def _upload_page(client, site, model, export, **fields) -> Trend:
    r = client.post(
        f"/measured/trends/upload/?site={site.pk}",
        {
            "site": site.pk,
            "system_model": model.pk,
            "file": SimpleUploadedFile("Zuluft.csv", export["bytes"]),
            "timezone": "Europe/Berlin",
            "step": "1",
            "max_gap": "60",
            "change_of_value": "Ventil",
            **fields,
        },
    )
    assert r.status_code == 302, r.context and r.context["form"].errors
    return Trend.objects.order_by("-pk").first()


def _map_page(client, trend, rows: dict) -> None:
    """The mapping page's rows: point -> variable, the unit left empty."""
    post = {}
    for i, p in enumerate(trend.detected["points"]):
        if p["name"] in rows:
            post[f"var-{i}"], post[f"unit-{i}"] = rows[p["name"]], ""
    r = client.post(f"/measured/trends/{trend.pk}/mapping/", post)
    assert r.status_code == 302


def test_the_site_page_shows_and_sets_the_default_temperature_unit(people):
    site = people.site_a
    c = client_for(people.engineer)
    page = c.get(f"/sites/{site.pk}/members/").content.decode()
    assert 'id="site-settings"' in page and 'name="temperature_unit"' in page
    r = c.post(
        f"/sites/{site.pk}/members/",
        {"action": "settings", "timezone": "Europe/Berlin", "temperature_unit": "degC"},
    )
    assert r.status_code == 302
    site.refresh_from_db()
    assert (site.timezone, site.temperature_unit) == ("Europe/Berlin", "degC")
    listing = c.get("/sites/").content.decode()
    assert '<td data-field="temperature_unit">°C</td>' in listing

    r = c.post(
        f"/sites/{site.pk}/members/",
        {"action": "settings", "timezone": "Mars/Olympus", "temperature_unit": "kelvin"},
    )
    assert r.status_code == 200
    errors = r.context["settings_form"].errors
    assert "Mars/Olympus" in str(errors["timezone"]) and "temperature_unit" in errors
    site.refresh_from_db()
    assert (site.timezone, site.temperature_unit) == ("Europe/Berlin", "degC")
    form = {"action": "settings", "timezone": "UTC", "temperature_unit": "K"}
    assert client_for(people.viewer).post(f"/sites/{site.pk}/members/", form).status_code == 403
    assert client_for(people.outsider).post(f"/sites/{site.pk}/members/", form).status_code == 404
    assert Site.objects.get(pk=site.pk).temperature_unit == "degC"


def test_a_degc_export_without_units_reads_in_the_sites_default(people, reheater, export):
    site = people.site_a
    site.temperature_unit = "degC"
    site.save()
    c = client_for(people.engineer)
    page = c.get(f"/measured/trends/upload/?site={site.pk}").content.decode()
    assert '<option value="degC" selected>' in page  # proposed: the site's default

    trend = _upload_page(c, site, reheater, export, temperature_unit="degC")
    assert trend.options["temperature_unit"] == "degC"
    assert all(p["unit"] is None for p in trend.detected["points"])
    page = c.get(f"/measured/trends/{trend.pk}/").content.decode()
    assert "(a temperature: degC)" in page and 'id="temperature-unit">in degC' in page

    _map_page(c, trend, {"Zuluft": "T_air_out", "Pumpe": "pump_speed"})
    trend.refresh_from_db()
    assert trend.mapping == {
        "Zuluft": {"variable": "T_air_out", "unit": "degC"},  # a temperature: the default
        "Pumpe": {"variable": "pump_speed", "unit": ""},  # a ratio: in its variable's %
    }
    r = c.get(f"/measured/trends/{trend.pk}/steps/", STEPS)
    assert r.context["error"] is None, r.context["error"]
    (got,) = r.context["steps"]
    assert got["unit"] == "degC" and got["r_before"] == pytest.approx(19.0, abs=1e-6)
    for name in kpi.ALL_NAMES:
        want = export["steps"]["kpis"][name]
        assert got["kpis"][name] == pytest.approx(want, rel=1e-4, abs=1e-9), name

    # The site's default changes later: the trend keeps the unit it was uploaded with.
    site.temperature_unit = "degF"
    site.save()
    r = c.get(f"/measured/trends/{trend.pk}/steps/", STEPS)
    assert r.context["steps"][0]["kpis"]["iae"] == pytest.approx(got["kpis"]["iae"])


def test_the_api_upload_takes_the_sites_default_unless_it_names_one(people, reheater, export):
    site = people.site_a
    site.temperature_unit = "degC"
    site.save()
    api = api_for(people.engineer)
    made = {}
    for unit in (None, "K", ""):
        data = {
            "site": site.pk,
            "system_model": reheater.pk,
            "file": SimpleUploadedFile("Zuluft.csv", export["bytes"]),
            "timezone": "Europe/Berlin",
            "step": 1,
            "max_gap": 60,
            "change_of_value": ["Ventil"],
        }
        if unit is not None:
            data["temperature_unit"] = unit
        r = api.post("/api/trends/", data, format="multipart")
        assert r.status_code == 201, r.json()
        made[unit] = r.json()
    assert made[None]["options"]["temperature_unit"] == "degC"
    assert made["K"]["options"]["temperature_unit"] == "K"
    assert made[""]["options"]["temperature_unit"] is None  # none, said so
    mapping = {"Zuluft": {"variable": "T_air_out"}, "Pumpe": {"variable": "pump_speed"}}
    r = api.put(f"/api/trends/{made['K']['id']}/mapping/", {"mapping": mapping}, format="json")
    assert r.status_code == 200 and r.json()["mapping"]["Zuluft"]["unit"] == "K"
    bad = {**data, "file": SimpleUploadedFile("b.csv", export["bytes"]), "temperature_unit": "C"}
    r = api.post("/api/trends/", bad, format="multipart")
    assert r.status_code == 400 and "temperature_unit" in r.json()


def test_without_a_default_a_setpoint_without_a_unit_is_refused_with_a_remedy(
    people, reheater, export
):
    c = client_for(people.engineer)
    trend = _upload_page(c, people.site_a, reheater, export)
    assert trend.options["temperature_unit"] is None
    _map_page(c, trend, {"Zuluft": "T_air_out", "Pumpe": "pump_speed"})
    trend.refresh_from_db()
    assert trend.mapping["Zuluft"] == {"variable": "T_air_out", "unit": ""}
    r = c.get(f"/measured/trends/{trend.pk}/steps/", STEPS)
    assert "Sollwert" in r.context["error"] and not r.context.get("steps")
