"""A German BMS export in a real browser (Debian's chromium through Playwright), from upload to
an assessment on the model calibrated to it: an engineer uploads a degC pump-loop step test of
the bundled reheater (``;``, decimal comma, ``dd.mm.yyyy HH:MM:SS`` in Europe/Berlin across the
end of daylight saving time, the valve logged on change of value), declares the valve as the
page proposes, maps the points (the setpoint has no FMU variable: only its unit), gets the step
KPIs of the same trend in K, replays the step on the model (the engine's numbers), calibrates
the air sensor's time constant of the plant that logged it (its progress, the value and its
standard error), stores the calibrated version and starts an assessment on it."""

from __future__ import annotations

import math
import os

import pytest

from assessment.advice import kpi
from assessment.measured.replay import replay_step
from assessment.measured.steps import assess_steps
from assessment.measured.trends import read_trend, resample
from tests.assessment.test_measured import pump_loop_config, simulated_step
from tests.assessment.test_measured_units import _english, _german, _loop
from tests.e2e.test_browser import browser_page  # noqa: F401 - the fixture, found by name
from tests.e2e.test_measured_browser import calibrated
from tests.webapp.harness import TMP, Worker, purge_queue, wait_for
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, SystemModel
from webapp.measured.models import Trend

pytestmark = [pytest.mark.browser, pytest.mark.redis, pytest.mark.django_db(transaction=True)]

# Playwright's sync API runs an event loop in this thread; the ORM calls below are plain
# synchronous calls of the test itself, not of a coroutine.
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")

TYPE = "reheater-pump-loop"
MAPPING = {
    "Sollwert": ("", "degC"),
    "Zuluft": ("T_air_out", "degC"),
    "Pumpe": ("pump_speed", "%"),
}
#: The plant that logged the trend: the bundled reheater with a slower air sensor.
TRUE_TAU = 130.0
CONTROLLER = {"kp": 6.0, "ti": 200.0}
HELD = "pump_control=0, valve_control=1, T_f_set=320.65"


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """The step test of the plant with its true sensor, as a German and an English export;
    the engine's steps of the K trend, and its replay of the degC trend's step on the
    bundled type's model with the controller the plant ran with."""
    config = pump_loop_config(**CONTROLLER)
    config["system"]["parameters"] = {"tau_air_sensor": TRUE_TAU}
    loop = _loop(simulated_step(config))
    folder = tmp_path_factory.mktemp("german")
    german, english = folder / "Zuluft_Pumpe_DE.csv", folder / "ahu_K.csv"
    german.write_text(_german(loop), encoding="cp1252")
    english.write_text(_english(loop), encoding="utf-8")
    series = resample(read_trend(english), step=1.0, max_gap=60.0)
    (want,) = assess_steps(series, r="setpoint", y="supply air", u="pump", window=1800.0)
    points = {"r": "Sollwert", "y": "Zuluft", "u": "Pumpe"}
    trend = read_trend(german, timezone="Europe/Berlin", target_units={"Zuluft": "K", "Pumpe": "%"})
    local = resample(trend, step=1.0, max_gap=60.0, change_of_value=["Ventil"])
    (step,) = assess_steps(local, window=1800.0, unit="degC", **points)
    replay = replay_step(pump_loop_config(**CONTROLLER), local, step, **points)
    return {"german": german, "steps": want, "replay": replay}


def _value(page, selector: str) -> float | None:
    text = page.get_attribute(selector, "data-value")
    return None if text == "None" else float(text)


def _upload(page, url: str, path) -> Trend:
    page.goto(url)
    page.click("[id^=trend-upload-]")
    page.select_option("#id_system_type", TYPE)  # the bundled reheater, stored for the site
    page.set_input_files("#id_file", str(path))
    page.fill("#id_timezone", "Europe/Berlin")
    page.fill("#id_step", "1")
    page.fill("#id_max_gap", "60")
    page.click("#trend-submit")
    page.wait_for_selector("#detected")
    return Trend.objects.order_by("-pk").first()


def test_a_german_degc_export_from_upload_to_an_assessment_on_its_calibrated_model(
    django_db_setup,
    live_server,
    people_tx,
    browser_page,  # noqa: F811 - the fixture imported above
    exports,
):
    page = browser_page
    purge_queue()
    worker = Worker(concurrency=2, visibility_timeout=60.0).start()
    try:
        page.goto(f"{live_server.url}/login/")
        page.fill("#id_username", "eng")
        page.fill("#id_password", "pw-eng-123")
        page.click("#login-submit")
        page.wait_for_url(f"{live_server.url}/")
        page.click("nav >> text=Measured data")
        trend = _upload(page, page.url, exports["german"])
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

        # The step's KPIs: those of the same trend in K.
        page.click("#to-steps")
        page.select_option("#r", "Sollwert")
        page.select_option("#y", "Zuluft")
        page.select_option("#u", "Pumpe")
        page.select_option("#system_type", TYPE)
        page.fill("#kp", str(CONTROLLER["kp"]))
        page.fill("#ti", str(CONTROLLER["ti"]))
        page.click("#steps-submit")
        page.wait_for_selector("#step-table")
        assert page.locator("#step-table tbody tr").count() == 1
        head = page.text_content("#step-table thead")
        assert "From (degC)" in head and "IAE (K·s)" in head
        want = exports["steps"]
        for name in kpi.ALL_NAMES:
            cell = _value(page, f"#step-table td[data-kpi='{name}']")
            expected = want["kpis"][name]
            if expected is None:
                assert cell is None, name
            else:
                assert cell == pytest.approx(expected, rel=1e-4, abs=1e-9), name
        page.wait_for_selector("#plot-step-0[data-drawn='1']", timeout=20000)
        page.screenshot(path=str(TMP / "measured_units.png"), full_page=True)

        # The step replayed on the model by the worker: the engine's replay of the same trend.
        page.click("#replay-0")
        page.wait_for_selector("#replay-nrmse", timeout=120000)  # the page reloads until then
        replay = exports["replay"]
        assert _value(page, "#replay-nrmse") == pytest.approx(replay["nrmse_y"], rel=1e-6)
        for name in kpi.ALL_NAMES:
            for field in ("measured", "simulated"):
                cell = _value(page, f"#replay-kpis tr[data-kpi='{name}'] td[data-field='{field}']")
                expected = replay[f"kpis_{field}"][name]
                if expected is None:
                    assert cell is None, (name, field)
                else:
                    assert cell == pytest.approx(expected, rel=1e-6, abs=1e-9), (name, field)
        page.wait_for_selector("#plot-replay[data-drawn='1']", timeout=20000)

        # The air sensor's time constant calibrated to the trend.
        page.goto(f"{live_server.url}/measured/trends/{trend.pk}/")
        page.click("#to-calibrate")
        page.fill("#cal-name", "air sensor of the German export")
        page.select_option("#tuner-0", "tau_air_sensor")
        page.fill("#low-0", "50")
        page.fill("#high-0", "250")
        page.fill("#held", HELD)
        page.fill("#warmup", "60")
        page.click("#calibrate-submit")
        page.wait_for_selector("#calibration-bar")
        c, _ = calibrated(page, "air sensor of the German export", worker)
        row = "#recovery-table tr[data-tuner='tau_air_sensor']"
        value = _value(page, f"{row} td[data-field='value']")
        error = _value(page, f"{row} td[data-field='standard_error']")
        assert value == pytest.approx(TRUE_TAU, rel=0.05)
        assert value == pytest.approx(c.result["parameters"]["tau_air_sensor"]["value"])
        assert math.isfinite(error) and 0 < error < 0.05 * value
        assert "yes" in page.text_content(f"{row}")  # identifiable
        page.wait_for_selector("#plot-fit[data-drawn='1']", timeout=20000)

        # The calibrated model as version 2 of the site's reheater, an assessment on it.
        page.click("#store-version")
        page.wait_for_selector("#model-version")
        version = SystemModel.objects.get(parent=trend.system_model)
        assert version.version == 2
        assert version.parameters["tau_air_sensor"] == pytest.approx(value)
        page.click("#assess-version")
        page.wait_for_selector("#config-form")
        page.fill("#id_name", "Pump loop on the calibrated sensor")
        page.fill("#id_n_scenarios", "1")
        page.click("#run")
        page.wait_for_selector(".status-card")
        a = Assessment.objects.get(name="Pump loop on the calibrated sensor")
        assert a.system_model_id == version.pk
        a = wait_for(
            lambda: Assessment.objects.filter(pk=a.pk, resolved_config__isnull=False).first(),
            timeout=120,
            interval=0.2,
            what="the assessment's plan",
        )
        workflow.cancel(a)  # the scenarios themselves are the assessment workflow's tests
        used = a.resolved_config["system"]["parameters"]
        assert used["tau_air_sensor"] == pytest.approx(value, rel=1e-12)
        assert a.resolved_config["system"]["y"] == "T_air_out"
    finally:
        worker.stop()
        # The ORM calls above ran in Playwright's context, which has connections of its own.
        from django.db import connections

        connections.close_all()
