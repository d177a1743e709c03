"""The result pages in Debian's chromium, on stored results (no worker): what an engineer and a
facility manager see of infeasible scenarios, the suggestion, compare, the report, and the
dashboard at phone width. Screenshots go to the test's temporary folder (SCREENSHOTS)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from tests.e2e.test_browser import CHROMIUM, CHROMIUM_ARGS
from tests.webapp.harness import TMP, make_done_assessment
from tests.webapp.test_truth import with_infeasible

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")

SCREENSHOTS = Path(os.environ.get("LOOPCHECK_SCREENSHOTS") or TMP / "screenshots")


@pytest.fixture(scope="module")
def chromium():
    """One chromium for a module's tests (a launch costs about a second of CPU)."""
    if not shutil.which(CHROMIUM):
        pytest.fail(f"{CHROMIUM} is missing: apt-get install -y chromium")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


@pytest.fixture
def browser(chromium):
    """The module's chromium; each test's contexts (cookies, storage, pages that poll) are
    closed when it ends, so a test sees nothing of another's session."""
    yield chromium
    for context in list(chromium.contexts):
        context.close()


def open_as(browser, live_server, username: str, password: str, *, width=1400, height=1000):
    context = browser.new_context(viewport={"width": width, "height": height})
    page = context.new_page()
    page.goto(f"{live_server.url}/login/")
    page.fill("#id_username", username)
    page.fill("#id_password", password)
    page.click("#login-submit")
    page.wait_for_url(f"{live_server.url}/")
    return page


def shot(page, name: str) -> None:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / f"{name}.png"), full_page=True)


def drawn(page, selector: str) -> None:
    page.wait_for_selector(f"{selector}[data-drawn='1']", timeout=20000)


@pytest.fixture
def close_db():
    yield
    from django.db import connections

    connections.close_all()


def test_results_page_shows_infeasible_scenarios_grey_with_their_reason(
    django_db_setup, live_server, people_tx, browser, close_db
):
    a = with_infeasible(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123")
    page.goto(f"{live_server.url}/assessments/{a.pk}/")
    for plot in ("#plot-step", "#plot-eta-params", "#plot-eta-scenarios"):
        drawn(page, plot)
    row = page.locator("#scenario-table tr[data-index='0']")
    assert "infeasible" in row.locator(".status").inner_text()
    assert "no controller can reach it" in row.locator(".reason").inner_text()
    names = page.evaluate(
        "() => document.getElementById('plot-eta-params')._fullData.map(t => t.name)"
    )
    assert names == ["scenarios", "infeasible (no η)"]
    # The step response of the infeasible scenario starts before the step.
    page.select_option("#scenario-select", "0")
    drawn(page, "#plot-step")
    first_x = page.evaluate(
        "() => Math.min(...document.getElementById('plot-step')._fullData[0].x)"
    )
    assert first_x < 0
    shot(page, "results")


def test_run_again_waits_for_a_confirmation(
    django_db_setup, live_server, people_tx, browser, close_db
):
    a = make_done_assessment(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123")
    page.goto(f"{live_server.url}/assessments/{a.pk}/")
    questions = []

    def dismiss(dialog):
        questions.append(dialog.message)
        dialog.dismiss()

    page.on("dialog", dismiss)
    page.click("#run-again")
    page.wait_for_timeout(300)
    assert questions and "deletes the 2 stored scenario results" in questions[0]
    assert page.url.endswith(f"/assessments/{a.pk}/")
    a.refresh_from_db()
    assert a.status == "done" and a.results.count() == 2


def test_compare_and_report_screens(django_db_setup, live_server, people_tx, browser, close_db):
    before = with_infeasible(people_tx.site_a, people_tx.engineer, name="before")
    after = make_done_assessment(people_tx.site_a, people_tx.engineer, name="after")
    page = open_as(browser, live_server, "eng", "pw-eng-123")
    page.goto(f"{live_server.url}/assessments/compare/?a={before.pk}&b={after.pk}")
    drawn(page, "#plot-compare")
    assert page.inner_text("#n-both") == "1"
    assert "not compared" in page.inner_text("#compare-table tr[data-index='0']")
    shot(page, "compare")
    viewer = open_as(browser, live_server, "view", "pw-view-123")
    viewer.goto(f"{live_server.url}/assessments/{before.pk}/report/")
    drawn(viewer, "#report-step")
    assert "cannot be reached by any controller" in viewer.inner_text("main")
    shot(viewer, "report")


def test_scenario_table_fits_sorts_by_status_and_by_keyboard(
    django_db_setup, live_server, people_tx, browser, close_db
):
    a = with_infeasible(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123", width=1280)
    page.goto(f"{live_server.url}/assessments/{a.pk}/")
    headers = page.eval_on_selector_all("#scenario-table th", "els => els.map(e => e.innerText)")
    assert "setpoint, final (K)" in headers and "setpoint.final" not in headers
    assert "settling time (s)" in headers and "optimal Kp (%/K)" in headers
    sizes = page.eval_on_selector(".table-wrap", "w => [w.scrollWidth, w.clientWidth]")
    assert sizes[0] <= sizes[1], sizes  # the table fits its box
    # Status: ok first when ascending; by keyboard: focus the header's button, press Enter.
    status = page.locator("#scenario-table th", has_text="status").locator("button")
    status.focus()
    page.keyboard.press("Enter")
    order = page.eval_on_selector_all(
        "#scenario-table tbody tr", "rows => rows.map(r => r.dataset.index)"
    )
    assert order == ["1", "0"]
    assert page.get_attribute("#scenario-table th:nth-child(2)", "aria-sort") == "ascending"
    page.keyboard.press("Enter")
    assert page.get_attribute("#scenario-table th:nth-child(2)", "aria-sort") == "descending"
    assert page.eval_on_selector_all(
        "#scenario-table tbody tr", "rows => rows.map(r => r.dataset.index)"
    ) == ["0", "1"]
    page.check("#show-more")
    assert page.locator("#scenario-table th.more").first.is_visible()


def test_every_figure_has_a_two_button_mode_bar_without_cloud_buttons(
    django_db_setup, live_server, people_tx, browser, close_db
):
    a = with_infeasible(people_tx.site_a, people_tx.engineer)
    b = make_done_assessment(people_tx.site_a, people_tx.engineer, name="b")
    page = open_as(browser, live_server, "eng", "pw-eng-123")
    for url, plots in (
        (f"/assessments/{a.pk}/", ["#plot-step", "#plot-eta-params", "#plot-eta-scenarios"]),
        (f"/assessments/{a.pk}/report/", ["#report-step", "#report-eta"]),
        (f"/assessments/compare/?a={a.pk}&b={b.pk}", ["#plot-compare"]),
    ):
        page.goto(live_server.url + url)
        for plot in plots:
            drawn(page, plot)
            buttons = page.eval_on_selector_all(
                f"{plot} .modebar-btn", "bs => bs.map(b => b.getAttribute('data-title'))"
            )
            assert len(buttons) == 2, (url, plot, buttons)
            assert not any("Cloud" in (t or "") or "Chart Studio" in (t or "") for t in buttons)
        stops = page.evaluate(
            "() => Array.from(document.querySelectorAll('.plot *'))"
            ".filter(e => e.tabIndex >= 0).length"
        )
        assert stops == 2 * len(plots), (url, stops)  # two tab stops per figure
    report = page.request.get(f"{live_server.url}/assessments/{a.pk}/report.html").text()
    assert '"showSendToCloud": false' in report and '"modeBarButtons"' in report


def test_the_pages_load_the_partial_plotly_bundle(
    django_db_setup, live_server, people_tx, browser, close_db
):
    from webapp.assessments.templatetags.loopcheck import PLOTLY_BUNDLE, plotly_source

    if plotly_source()[0] != PLOTLY_BUNDLE:
        pytest.fail("the partial plotly.js bundle is not built: make plotly")
    a = make_done_assessment(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123")
    page.goto(f"{live_server.url}/assessments/{a.pk}/")
    src = page.get_attribute("script[src*='plotly']", "src")
    assert src.startswith("/static/build/plotly-loopcheck.min.js?v=")
    drawn(page, "#plot-eta-params")  # scatter3d is in the bundle


def test_form_errors_come_in_one_summary_that_takes_focus(
    django_db_setup, live_server, people_tx, browser, close_db
):
    from tests.webapp.harness import make_system_model

    model = make_system_model(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123")
    page.goto(
        f"{live_server.url}/assessments/new/?site={people_tx.site_a.pk}&system=model:{model.pk}"
    )
    page.fill("#id_kp", "abc")
    page.fill("#id_ti", "-5")
    page.fill("#id_n_scenarios", "0")
    page.fill("#id_ref_kp_0", "60")
    page.fill("#id_ref_kp_1", "50")
    page.click("#save")
    page.wait_for_selector("#form-errors")
    assert page.evaluate("document.activeElement.id") == "form-errors"
    assert page.locator("#form-errors li").count() == 4
    page.click("#form-errors a[href='#id_ti']")
    assert page.evaluate("location.hash") == "#id_ti"
    shot(page, "form-errors")


def test_phone_width_pages_do_not_scroll_sideways_and_start_with_a_skip_link(
    django_db_setup, live_server, people_tx, browser, close_db
):
    a = with_infeasible(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123", width=375, height=800)
    for url in ("/", f"/assessments/{a.pk}/", f"/assessments/{a.pk}/report/", "/sites/"):
        page.goto(live_server.url + url)
        width = page.evaluate("document.documentElement.scrollWidth")
        assert width <= 375, (url, width)
        if url == "/":
            shot(page, "mobile-dashboard")
            page.keyboard.press("Tab")
            assert page.evaluate("document.activeElement.className") == "skip-link"
            page.keyboard.press("Enter")
            assert page.evaluate("document.activeElement.id") == "main"
    unlabeled = page.evaluate(
        """() => Array.from(document.querySelectorAll('input:not([type=hidden]), select'))
              .filter(e => !e.labels.length && !e.getAttribute('aria-label')).length"""
    )
    assert unlabeled == 0


def test_the_printed_report_shows_still_pictures_of_its_figures(
    django_db_setup, live_server, people_tx, browser, close_db
):
    a = with_infeasible(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "view", "pw-view-123")
    page.goto(f"{live_server.url}/assessments/{a.pk}/report/")
    for plot in ("#report-step", "#report-eta"):
        page.wait_for_selector(f"{plot}[data-print-ready='1']", state="attached", timeout=30000)
    page.emulate_media(media="print")
    pictures = page.eval_on_selector_all(
        "img.print-image",
        "imgs => imgs.map(i => [i.naturalWidth, i.getBoundingClientRect().width > 0])",
    )
    assert pictures == [[1000, True], [1000, True]]
    assert page.eval_on_selector_all(
        ".plot", "els => els.every(e => getComputedStyle(e).display === 'none')"
    )
    pdf = page.pdf(format="A4")
    assert pdf.startswith(b"%PDF") and len(pdf) > 50_000  # the pictures are in it
    shot(page, "report-print")


def test_report_html_prints_still_pictures_of_every_figure_the_3d_one_too(
    django_db_setup, live_server, people_tx, browser, close_db
):
    from assessment.report.html import report_html
    from webapp.assessments import results

    a = with_infeasible(people_tx.site_a, people_tx.engineer)
    html = report_html(results.results_dict(a, trajectories="preview"))
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    page.set_content(html, wait_until="load", timeout=120000)  # a loaded machine parses slowly
    page.wait_for_function(
        "document.querySelectorAll('img.print-image').length === "
        "document.querySelectorAll('.plotly-graph-div').length",
        timeout=30000,
    )
    page.emulate_media(media="print")
    sizes = page.eval_on_selector_all(
        "img.print-image", "imgs => imgs.map(i => i.naturalWidth * i.naturalHeight)"
    )
    assert len(sizes) == 3 and all(s > 0 for s in sizes)
    shot(page, "report-html-print")


def test_a_click_anywhere_in_a_tall_header_sorts(
    django_db_setup, live_server, people_tx, browser, close_db
):
    a = with_infeasible(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123")
    page.goto(f"{live_server.url}/assessments/{a.pk}/")
    header = page.locator("#scenario-table th", has_text="η").first
    header.scroll_into_view_if_needed()
    box = header.bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + 3)  # above the button's text
    assert header.get_attribute("aria-sort") == "ascending"
    order = page.eval_on_selector_all(
        "#scenario-table tbody tr", "rows => rows.map(r => r.dataset.index)"
    )
    assert order == ["1", "0"]  # the infeasible scenario has no eta: last


def test_a_real_infeasible_reheater_scenario_shows_why_before_the_step(
    django_db_setup, live_server, people_tx, browser, close_db
):
    """Scenario 0 of the pump-loop example asks for 290.7 K, below what the reheater holds
    with the pump off (about 293.2 K): its plot starts with y above the setpoint."""
    import json as json_
    from pathlib import Path

    from django.utils import timezone

    from assessment import pipeline
    from webapp.assessments import workflow
    from webapp.assessments.models import Assessment, Status

    config = json_.loads(Path("examples/reheater-pump-loop.json").read_text())
    config["simulation"]["reference"] = {"max_evaluations": 20}
    plan = pipeline.plan(config)
    result = pipeline.run_scenario(plan["config"], plan["scenarios"][0])
    assert result["feasible"] is False and "no controller can reach it" in (
        result["infeasible_reason"] or ""
    )
    a = Assessment.objects.create(
        site=people_tx.site_a,
        name="Pump loop, scenario 0",
        config=config,
        status=Status.DONE,
        resolved_config=plan["config"],
        plan=plan["scenarios"][:1],
        parameter_names=plan["parameter_names"],
        n_scenarios=1,
        summary=pipeline.summarize(plan["config"], [result]),
        started_at=timezone.now(),
        finished_at=timezone.now(),
    )
    workflow.store_scenario(a.pk, result)
    page = open_as(browser, live_server, "eng", "pw-eng-123")
    page.goto(f"{live_server.url}/assessments/{a.pk}/")
    page.select_option("#scenario-select", "0")
    drawn(page, "#plot-step")
    before = page.evaluate(
        """() => { var d = document.getElementById('plot-step')._fullData;
                   return [d[0].y[0], d[1].y[0], d[0].x[0]]; }"""
    )
    r_before, y_before, x_first = before
    assert x_first < 0  # the steady part before the step is drawn
    assert y_before - r_before > 2.0  # y holds about 293.2 K, the setpoint asks 290.7 K
    assert "no controller can reach it" in page.inner_text("#scenario-table")
    page.locator("#plot-step").scroll_into_view_if_needed()
    page.locator(".plots .wide").screenshot(path=str(SCREENSHOTS / "infeasible-step.png"))
