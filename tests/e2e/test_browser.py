"""A commissioning engineer in a real browser (Debian's chromium through Playwright): log in,
create an assessment of the bundled reheater with a few scenarios, watch the progress reach
100 %, open the results, check that every plot holds data, download the CSV."""

from __future__ import annotations

import csv
import io
import os
import shutil

import pytest
from django.db import connections
from playwright.sync_api import Error as PlaywrightError

from tests.webapp.harness import TMP, Worker, purge_queue
from webapp.assessments import systems
from webapp.assessments.models import Assessment, Status

pytestmark = [pytest.mark.browser, pytest.mark.redis, pytest.mark.django_db(transaction=True)]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
N = 3

# Playwright's sync API runs an event loop in this thread; the ORM calls below are plain
# synchronous calls of the test itself, not of a coroutine.
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")


@pytest.fixture
def browser_page():
    if not shutil.which(CHROMIUM):
        pytest.fail(f"{CHROMIUM} is missing: apt-get install -y chromium")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        context = browser.new_context(
            viewport={"width": 1400, "height": 1000}, accept_downloads=True
        )
        page = context.new_page()
        yield page
        context.close()
        browser.close()
        # Inside Playwright's sync API the test's ORM calls run in a context of their own
        # (contextvars), so Django opens them a connection of their own, which the test
        # database's teardown does not close: PostgreSQL then refuses to drop the database
        # that it is still connected to. Closed here, while that context is current.
        connections.close_all()


def submit_pump_loop(page, name: str, n_scenarios: int) -> None:
    """Fill the config form on the reheater as the paper's pump loop (Table 4a's tested PI, a
    setpoint step from 292.15 K to 294-298 K) and run it."""
    page.select_option("#id_y", "T_air_out")
    page.select_option("#id_u", "pump_speed")
    page.fill("#id_name", name)
    page.fill("#id_kp", "1.2")
    page.fill("#id_ti", "130")
    page.fill("#id_n_scenarios", str(n_scenarios))
    page.fill("#id_sim_time", "3600")
    page.fill("#id_initialization_time", "1800")
    page.select_option("#id_sp-function", "step")
    page.fill("#id_sp-initial_0", "292.15")
    page.fill("#id_sp-initial_1", "")
    page.fill("#id_sp-final_0", "294")
    page.fill("#id_sp-final_1", "298")
    page.click("#run")


def reheater_type() -> str | None:
    names = [t["name"] for t in systems.system_types()]
    pump = [n for n in names if "reheater" in n and "pump" in n]
    return pump[0] if pump else next((n for n in names if "reheater" in n), None)


def test_engineer_runs_a_reheater_assessment_in_the_browser(
    django_db_setup, live_server, people_tx, browser_page
):
    # django_db_setup is named before live_server so that the server (and its database
    # connections) stops before the test database is dropped.
    page = browser_page
    purge_queue()
    worker = Worker(concurrency=2, visibility_timeout=60.0).start()
    try:
        page.goto(f"{live_server.url}/login/")
        page.fill("#id_username", "eng")
        page.fill("#id_password", "pw-eng-123")
        page.click("#login-submit")
        page.wait_for_url(f"{live_server.url}/")

        site = people_tx.site_a.pk
        kind = reheater_type()
        page.goto(f"{live_server.url}/assessments/new/?site={site}")
        # The bundled reheater: its system type when the registry has one, else the model itself.
        page.select_option("#system", f"type:{kind}" if kind else "lib:reheater")
        page.wait_for_selector("#config-form")
        # Variables come from lists read from the model description.
        options = page.eval_on_selector_all("#id_y option", "els => els.map(e => e.value)")
        assert "T_air_out" in options and "T_f_out" in options
        submit_pump_loop(page, "Reheater pump loop in the browser", N)

        page.wait_for_selector(".status-card")
        a = Assessment.objects.get(name="Reheater pump loop in the browser")
        seen = set()

        def progress_text():
            try:
                text = page.text_content(".status-card [data-field='text']") or ""
                seen.add(text.strip())
                return page.query_selector("#eta-mean") is not None
            except PlaywrightError:
                # The page reloads itself when the run ends: a read during that navigation
                # meets no page, or a context or handle of the old one (Playwright words it in
                # several ways); the next poll reads the new page, and the run's outcome is
                # checked after the loop.
                return False

        deadline_ok = False
        for _ in range(1200):  # the page polls and reloads itself once the run is done
            if progress_text():
                deadline_ok = True
                break
            page.wait_for_timeout(100)
        a.refresh_from_db()
        assert deadline_ok, (a.status, a.error, seen, worker.log()[-3000:])
        assert a.status == Status.DONE
        width = page.eval_on_selector(".status-card .progress .bar span", "e => e.style.width")
        assert width == "100%"
        assert any(t.startswith(f"{N} of {N}") for t in seen)

        # Each plot holds data (points as plotly drew them).
        for plot in ("#plot-step", "#plot-eta-params", "#plot-eta-scenarios"):
            page.wait_for_selector(f"{plot}[data-drawn='1']", timeout=20000)
            points = int(page.get_attribute(plot, "data-points"))
            assert points > 0, plot
        assert page.locator("#scenario-table tbody tr").count() == N
        page.screenshot(path=str(TMP / "results.png"), full_page=True)

        # Sorting by eta orders the rows; scenarios without eta (infeasible) come last.
        eta_header = page.locator("#scenario-table th", has_text="η").first
        eta_header.click()
        column = page.eval_on_selector_all(
            "#scenario-table tbody tr", "rows => rows.map(r => r.dataset.index)"
        )
        results = list(a.results.all())
        ordered = sorted(results, key=lambda r: (not r.outcome.counted, r.eta, r.index))
        counted = [r.index for r in ordered if r.outcome.counted]
        assert [int(i) for i in column][: len(counted)] == counted
        assert {int(i) for i in column} == {r.index for r in results}

        with page.expect_download() as download_info:
            page.click("#download-csv")
        path = download_info.value.path()
        rows = list(csv.DictReader(io.StringIO(open(path).read())))
        assert len(rows) == N
        assert {int(r["index"]) for r in rows} == set(range(N))
        assert all(float(r["eta"]) > 0 for r in rows if r["status"] == "ok")
        assert all(r["eta"] == "" and r["reason"] for r in rows if r["status"] == "infeasible")
    finally:
        worker.stop()
        # The ORM calls above ran in Playwright's context, which has connections of its own.
        from django.db import connections

        connections.close_all()
