"""A German BMS export in a real browser (Debian's chromium through Playwright): an engineer
uploads a degC pump-loop step test of the bundled reheater (``;``, decimal comma,
``dd.mm.yyyy HH:MM:SS`` in Europe/Berlin across the end of daylight saving time, the valve
logged on change of value), declares the valve as the page proposes, maps the points (the
setpoint has no FMU variable: only its unit) and gets the step KPIs of the same trend in K."""

from __future__ import annotations

import os

import pytest

from assessment.advice import kpi
from assessment.measured.steps import assess_steps
from assessment.measured.trends import read_trend, resample
from tests.assessment.test_measured import pump_loop_config, simulated_step
from tests.assessment.test_measured_units import _english, _german, _loop
from tests.e2e.test_browser import browser_page  # noqa: F401 - the fixture, found by name
from tests.e2e.test_measured_browser import upload_trend
from tests.webapp.harness import TMP, fmu_bytes, make_system_model

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]

# Playwright's sync API runs an event loop in this thread; the ORM calls below are plain
# synchronous calls of the test itself, not of a coroutine.
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")

MAPPING = {
    "Sollwert": ("", "degC"),
    "Zuluft": ("T_air_out", "degC"),
    "Pumpe": ("pump_speed", "%"),
}


def test_a_german_degc_export_gives_the_kpis_of_the_k_trend_in_the_browser(
    django_db_setup,
    live_server,
    people_tx,
    browser_page,  # noqa: F811 - the fixture imported above
    tmp_path,
):
    page = browser_page
    loop = _loop(simulated_step(pump_loop_config()))
    german, english = tmp_path / "Zuluft_Pumpe_DE.csv", tmp_path / "ahu_K.csv"
    german.write_text(_german(loop), encoding="cp1252")
    english.write_text(_english(loop), encoding="utf-8")
    series = resample(read_trend(english), step=1.0, max_gap=60.0)
    (want,) = assess_steps(series, r="setpoint", y="supply air", u="pump", window=1800.0)
    model = make_system_model(
        people_tx.site_a, people_tx.engineer, name="Reheater", data=fmu_bytes("reheater")
    )
    try:
        page.goto(f"{live_server.url}/login/")
        page.fill("#id_username", "eng")
        page.fill("#id_password", "pw-eng-123")
        page.click("#login-submit")
        page.wait_for_url(f"{live_server.url}/")
        page.click("nav >> text=Measured data")
        trend = upload_trend(page, page.url, german, model=model.pk, step="1", max_gap="60")
        assert page.text_content("[data-detected='separator']") == "semicolon"
        assert page.text_content("[data-detected='decimal']") == "comma"
        assert page.text_content("[data-detected='time_format']") == "local time in Europe/Berlin"
        assert "repeats when daylight saving time ends" in page.text_content("#notes")
        assert page.text_content("#gaps").strip() != "none"

        # The valve logs only when it changes: the page proposes it, one click declares it.
        assert "Ventil" in page.text_content("#cov-proposal")
        page.click("#declare-cov")
        page.wait_for_selector("#detected")
        assert page.text_content("#change-of-value").strip() == "Ventil"
        assert page.text_content("#gaps").strip() == "none"
        assert page.query_selector("#cov-proposal") is None

        for row in page.query_selector_all("#mapping-table tbody tr"):
            point = row.get_attribute("data-point")
            if point in MAPPING:
                variable, unit = MAPPING[point]
                row.query_selector("select").select_option(variable)
                row.query_selector("input").fill(unit)
        page.click("#mapping-submit")
        page.wait_for_selector("#to-steps")
        trend.refresh_from_db()
        assert trend.mapping["Sollwert"] == {"variable": "", "unit": "degC"}

        page.click("#to-steps")
        page.select_option("#r", "Sollwert")
        page.select_option("#y", "Zuluft")
        page.select_option("#u", "Pumpe")
        page.click("#steps-submit")
        page.wait_for_selector("#step-table")
        assert page.locator("#step-table tbody tr").count() == 1
        head = page.text_content("#step-table thead")
        assert "From (degC)" in head and "IAE (K·s)" in head
        for name in kpi.ALL_NAMES:
            cell = page.get_attribute(f"#step-table td[data-kpi='{name}']", "data-value")
            expected = want["kpis"][name]
            if expected is None:
                assert cell == "None", name
            else:
                assert float(cell) == pytest.approx(expected, rel=1e-4, abs=1e-9), name
        page.wait_for_selector("#plot-step-0[data-drawn='1']", timeout=20000)
        page.screenshot(path=str(TMP / "measured_units.png"), full_page=True)
    finally:
        # The ORM calls above ran in Playwright's context, which has connections of its own.
        from django.db import connections

        connections.close_all()
