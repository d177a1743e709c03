"""Every page type fits a phone (375 px) in Debian's chromium: the page itself never scrolls
sideways; wide tables scroll inside their own box. The measured pages are opened with real
data too: a mapped trend, its measured step with KPIs and figure, the step's replay on the
model and a finished calibration with its fit."""

from __future__ import annotations

import os

import pytest

from assessment.measured import synthetic
from tests.e2e import test_pages
from tests.e2e.test_pages import open_as
from tests.webapp.harness import fmu_bytes, make_done_assessment, make_system_model, purge_queue
from tests.webapp.test_measured import CAL_MAPPING, CAL_OPTIONS, mapped, upload
from tests.webapp.test_measured_pages import FLOW_REQUEST
from tests.webapp.test_measured_replay import CONTROLLER, LOOP, MAPPING, OPTIONS

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")

chromium = test_pages.chromium  # the fixtures, by name
browser = test_pages.browser
close_db = test_pages.close_db

WIDEST = """() => {
  const page = document.documentElement.scrollWidth;
  const out = [...document.querySelectorAll('main *')].filter(e => {
    const r = e.getBoundingClientRect();
    return r.width > 0 && r.right > window.innerWidth + 1 && !e.closest('.table-wrap, .table-scroll, table.list, .plot, pre');
  }).slice(0, 3).map(e => e.tagName + (e.id ? '#' + e.id : '') + '.' + e.className);
  return [page, out];
}"""


def _pages(a, b, model) -> list[str]:
    return [
        "/",
        "/assessments/new/",
        f"/assessments/{a.pk}/",
        f"/assessments/{a.pk}/edit/",
        f"/assessments/{a.pk}/json/",
        f"/assessments/{a.pk}/report/",
        f"/assessments/compare/?a={a.pk}&b={b.pk}",
        "/sites/",
        "/models/upload/",
        f"/models/{model.pk}/",
        "/series/upload/",
        "/measured/",
        "/measured/trends/upload/",
    ]


def too_wide(page, base: str, urls: list[str], *, drawn: dict | None = None) -> dict:
    """{url: (page width, the first elements past 375 px)} of the pages wider than a phone;
    ``drawn``: url -> the selector of a figure to wait for (drawn with its data)."""
    out = {}
    for url in urls:
        response = page.goto(base + url)
        assert response.status < 400, (url, response.status)
        page.wait_for_load_state("load")
        if drawn and url in drawn:
            page.wait_for_selector(f"{drawn[url]}[data-drawn='1']", timeout=30000)
        width, culprits = page.evaluate(WIDEST)
        if width > 375:
            out[url] = (width, culprits)
    return out


def test_every_page_type_fits_375_px(django_db_setup, live_server, people_tx, browser, close_db):
    a = make_done_assessment(people_tx.site_a, people_tx.engineer, name="before")
    b = make_done_assessment(people_tx.site_a, people_tx.engineer, name="after")
    model = make_system_model(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123", width=375, height=800)
    pages = _pages(a, b, model) + [f"/sites/{people_tx.site_a.pk}/members/"]
    assert too_wide(page, live_server.url, pages) == {}


def measured_pages(people, folder) -> tuple[list[str], dict]:
    """The measured pages of real data (urls, url -> its figure): the synthetic plant's step
    test as a mapped trend with its steps and the step replayed (run here, as a worker runs it,
    into the cache the page reads), and a finished calibration of the synthetic reheater."""
    from urllib.parse import urlencode

    from assessment.measured.replay import replay_step
    from webapp.measured import calibrations, replays, steps
    from webapp.measured.models import CalibrationStatus

    made = synthetic.step_test(folder / "step")
    model = make_system_model(people.site_a, people.engineer, data=fmu_bytes("reheater"))
    model.parameters = dict(made["true"])
    model.save()
    trend = mapped(upload(people.site_a, model, people.engineer, made["trend"], OPTIONS), MAPPING)
    query = {**LOOP, **CONTROLLER, "step": 0}
    loop, controller = steps.loop_of(trend, query), steps.controller_of(query)
    # What the worker's task does, without its sandbox: no fork of a process with a browser's
    # and the live server's threads.
    config, series, step, keywords = steps.replay_job(trend, loop, controller, 0)
    result = replay_step(config, series, step, **keywords)
    replays.store(replays.key_of(trend, loop, controller, 0), result=result)

    problem = synthetic.reheater_problem(folder / "cal", hours=4.0, step=60.0)
    reheater = make_system_model(people.site_a, people.engineer, data=fmu_bytes("reheater"))
    options = {**CAL_OPTIONS, "step": 60.0, "max_gap": 900.0}
    cal_trend = mapped(
        upload(people.site_a, reheater, people.engineer, problem["trend"], options), CAL_MAPPING
    )
    calibration = calibrations.start(cal_trend, FLOW_REQUEST, people.engineer)
    purge_queue()  # run here, not by a worker
    calibrations.run(calibration.pk)
    calibration.refresh_from_db()
    assert calibration.status == CalibrationStatus.DONE, calibration.error

    steps_url = f"/measured/trends/{trend.pk}/steps/?{urlencode(LOOP)}"
    replay_url = f"/measured/trends/{trend.pk}/steps/replay/?{urlencode(query)}"
    drawn = {
        steps_url: "#plot-step-0",
        replay_url: "#plot-replay",
        f"/measured/calibrations/{calibration.pk}/": "#plot-fit",
    }
    return [f"/measured/trends/{trend.pk}/", *drawn], drawn


def test_the_measured_pages_with_data_fit_375_px(
    django_db_setup, live_server, people_tx, browser, close_db, tmp_path
):
    urls, drawn = measured_pages(people_tx, tmp_path)
    page = open_as(browser, live_server, "eng", "pw-eng-123", width=375, height=800)
    assert too_wide(page, live_server.url, urls, drawn=drawn) == {}


def test_the_loop_pages_with_a_trend_fit_375_px(
    django_db_setup, live_server, people_tx, browser, close_db, tmp_path
):
    from tests.webapp.test_loops import attach, make_loop

    loop = make_loop(people_tx.site_a, people_tx.engineer)
    attach(loop, "oscillating", tmp_path, people_tx.engineer)
    site = people_tx.site_a.pk
    urls = [
        f"/loops/?site={site}",
        f"/loops/report/?site={site}",
        f"/loops/new/?site={site}",
        f"/loops/import/?site={site}",
        f"/loops/{loop.pk}/",
        f"/loops/{loop.pk}/edit/",
    ]
    page = open_as(browser, live_server, "eng", "pw-eng-123", width=375, height=800)
    assert too_wide(page, live_server.url, urls) == {}
