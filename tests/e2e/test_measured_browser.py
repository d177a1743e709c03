"""Measured data in a real browser (Debian's chromium through Playwright): an engineer uploads
a synthetic trend of the reheater, sees what was detected, maps its points, sees a measured
step response with its KPIs, runs a calibration and watches its progress bar, sees the fit,
stores the calibrated model as a version and starts an assessment on it."""

from __future__ import annotations

import os

import pytest
from playwright.sync_api import Error as PlaywrightError

from assessment.measured import synthetic
from tests.assessment.test_measured import pump_loop_config, simulated_step, write_trend_csv
from tests.e2e.test_browser import (  # noqa: F401 - the fixture, found by name
    browser_page,
    submit_pump_loop,
)
from tests.webapp.harness import TMP, Worker, fmu_bytes, make_system_model, purge_queue
from tests.webapp.test_measured import CAL_MAPPING, STEP_MAPPING
from webapp.assessments.models import Assessment, SystemModel
from webapp.measured.models import Calibration, Trend

pytestmark = [pytest.mark.browser, pytest.mark.redis, pytest.mark.django_db(transaction=True)]

# Playwright's sync API runs an event loop in this thread; the ORM calls below are plain
# synchronous calls of the test itself, not of a coroutine.
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")


def upload_trend(page, url: str, path, *, model: int, step: str, max_gap: str, cov: str = ""):
    page.goto(url)
    page.click("[id^=trend-upload-]")
    page.select_option("#id_system_model", str(model))
    page.set_input_files("#id_file", str(path))
    page.fill("#id_timezone", "Europe/Berlin")
    page.fill("#id_step", step)
    page.fill("#id_max_gap", max_gap)
    page.fill("#id_change_of_value", cov)
    page.click("#trend-submit")
    page.wait_for_selector("#detected")
    return Trend.objects.order_by("-pk").first()


def map_points(page, trend: Trend, mapping: dict) -> None:
    for row in page.query_selector_all("#mapping-table tbody tr"):
        point = row.get_attribute("data-point")
        if point in mapping:
            row.query_selector("select").select_option(mapping[point]["variable"])
            row.query_selector("input").fill(mapping[point]["unit"])
    page.click("#mapping-submit")
    page.wait_for_selector("#to-steps")


def calibrated(page, name: str, worker) -> tuple[Calibration, set]:
    """Wait on a calibration's page until it shows the fit: the calibration, done, with its
    bar at 100 %, and the widths the bar was seen at before."""
    widths = set()
    for _ in range(1800):  # the page polls, then reloads itself with the fit
        try:
            if page.query_selector("#recovery-table") is not None:
                break
            widths.add(page.eval_on_selector("#calibration-bar", "e => e.style.width"))
        except PlaywrightError:
            pass  # a read during the reload; the page's outcome is checked below
        page.wait_for_timeout(100)
    c = Calibration.objects.get(name=name)
    assert c.status == "done", (c.status, c.error, worker.log()[-3000:])
    assert page.eval_on_selector("#calibration-bar", "e => e.style.width") == "100%"
    assert all(0.0 <= float(w.rstrip("%") or 0) <= 100.0 for w in widths), widths
    return c, widths


def test_engineer_calibrates_a_model_and_assesses_the_version_in_the_browser(
    django_db_setup,
    live_server,
    people_tx,
    browser_page,  # noqa: F811 - the fixture imported above
    tmp_path,
):
    page = browser_page
    problem = synthetic.reheater_problem(tmp_path, hours=4.0, step=60.0)
    step_csv = tmp_path / "pump_step.csv"
    write_trend_csv(step_csv, simulated_step(pump_loop_config()), r_before=292.15)
    model = make_system_model(
        people_tx.site_a, people_tx.engineer, name="Reheater", data=fmu_bytes("reheater")
    )
    purge_queue()
    worker = Worker(concurrency=2, visibility_timeout=60.0).start()
    try:
        page.goto(f"{live_server.url}/login/")
        page.fill("#id_username", "eng")
        page.fill("#id_password", "pw-eng-123")
        page.click("#login-submit")
        page.wait_for_url(f"{live_server.url}/")
        page.click("nav >> text=Measured data")
        index = page.url

        # The step test: detected, mapped, one step with the KPIs of the simulation.
        trend = upload_trend(page, index, step_csv, model=model.pk, step="1", max_gap="60")
        assert page.text_content("[data-detected='separator']") == "semicolon"
        assert page.text_content("[data-detected='time_format']") == "local time in Europe/Berlin"
        map_points(page, trend, STEP_MAPPING)
        page.click("#to-steps")
        page.select_option("#r", "Sollwert")
        page.select_option("#y", "Ist")
        page.select_option("#u", "Pumpe")
        page.click("#steps-submit")
        page.wait_for_selector("#step-table")
        assert page.locator("#step-table tbody tr").count() == 1
        itae = page.text_content("#step-table td[data-kpi='itae']")
        assert itae and itae.strip() != "—"
        page.wait_for_selector("#plot-step-0[data-drawn='1']", timeout=20000)
        assert int(page.get_attribute("#plot-step-0", "data-points")) > 0

        # The calibration trend: its gaps and the end of daylight saving time are shown.
        trend = upload_trend(
            page, index, problem["trend"], model=model.pk, step="60", max_gap="900", cov="valve"
        )
        assert "repeats when daylight saving time ends" in page.text_content("#notes")
        assert page.text_content("#gaps").count("–") == 2
        map_points(page, trend, CAL_MAPPING)
        page.click("#to-calibrate")
        page.fill("#cal-name", "two stages in the browser")
        for j, tuner in enumerate(problem["config"]["tuners"]):
            page.select_option(f"#tuner-{j}", tuner["name"])
            page.fill(f"#low-{j}", repr(tuner["bounds"][0]))
            page.fill(f"#high-{j}", repr(tuner["bounds"][1]))
        for k, c in enumerate(problem["config"]["classes"]):
            page.fill(f"#class-{k}", c["name"])
            page.fill(f"#class-start-{k}", "0")
            page.fill(f"#class-stop-{k}", "2")
            page.fill(f"#class-tuners-{k}", ", ".join(c["tuners"]))
            page.fill(f"#class-goals-{k}", ", ".join(c["goals"]))
        page.fill("#validation-start", "2")
        page.fill("#validation-stop", "4")
        page.fill("#held", "pump_control=0, valve_control=0")
        page.click("#calibrate-submit")
        page.wait_for_selector("#calibration-bar")

        c, _ = calibrated(page, "two stages in the browser", worker)
        # The default fit of this two-day trend takes well under a second in the worker, so
        # the bar may go from 0 to 100 % between two looks: that it moves through the fit is
        # the API's test (tests/e2e/test_measured_workflow.py, with a longer screening) and
        # the unit tests' (tests/webapp/test_calibration_progress.py).
        page.wait_for_selector("#plot-fit[data-drawn='1']", timeout=20000)
        assert int(page.get_attribute("#plot-fit", "data-points")) > 0
        rows = page.locator("#recovery-table tbody tr").count()
        assert rows == len(problem["config"]["tuners"])
        assert page.locator("#nrmse-table td[data-field='validation']").count() == 3
        page.screenshot(path=str(TMP / "calibration.png"), full_page=True)

        # The calibrated model as version 2, and an assessment on it.
        page.click("#store-version")
        page.wait_for_selector("#model-version")
        version = SystemModel.objects.get(parent=model)
        assert version.version == 2 and "version 2" in page.text_content("#model-version")
        page.click("#assess-version")
        page.wait_for_selector("#config-form")
        submit_pump_loop(page, "Pump loop on the calibrated reheater", 1)
        page.wait_for_selector(".status-card")
        a = Assessment.objects.get(name="Pump loop on the calibrated reheater")
        assert a.system_model_id == version.pk
        assert "Reheater v2 (model version 2)" in page.text_content("main")
    finally:
        worker.stop()
        # The ORM calls above ran in Playwright's context, which has connections of its own.
        from django.db import connections

        connections.close_all()
