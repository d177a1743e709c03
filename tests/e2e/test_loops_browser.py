"""A site's loops in a real browser (Debian's chromium through Playwright): an engineer imports
a point list of 5 loops, attaches a week's trend to each, the league ranks the oscillating loop
first, the portfolio report names it, a scheduled check (its clock moved on) re-assesses the
loop, "applied" records a change of its parameters and the loop's page shows before/after."""

from __future__ import annotations

import os
from datetime import timedelta

import pytest
from django.utils import timezone

from assessment.measured import loop_synthetic
from tests.e2e.test_browser import browser_page  # noqa: F401 - the fixture, found by name
from tests.webapp.harness import purge_queue
from webapp.loops.models import Loop, LoopAssessment, LoopTrend, ParameterChange, Trigger
from webapp.loops.tasks import check_loops, take_health

pytestmark = [pytest.mark.browser, pytest.mark.redis, pytest.mark.django_db(transaction=True)]

os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")

KINDS = {
    "AHU-1 heater": "fine",
    "AHU-2 heater": "oscillating",
    "Zone 3": "saturated",
    "Zone 4": "sluggish",
    "HC-1": "fine",
}


def point_list(tmp_path):
    lines = [
        "name,equipment,system,kp,ti,y_point,y_unit,u_point,u_unit,r_point,r_unit,tags,every_days"
    ]
    for k, name in enumerate(KINDS):
        lines.append(
            f"{name},{name.split()[0]},fopdt,8,900,P{k}.T,degC,P{k}.u,%,P{k}.Tsp,degC,heating,7"
        )
    path = tmp_path / "points.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_point_list_trends_league_report_schedule_and_applied(
    django_db_setup,
    live_server,
    people_tx,
    browser_page,  # noqa: F811 - the fixture imported above
    tmp_path,
):
    page = browser_page
    site = people_tx.site_a.pk
    page.goto(f"{live_server.url}/login/")
    page.fill("#id_username", "eng")
    page.fill("#id_password", "pw-eng-123")
    page.click("#login-submit")
    page.wait_for_url(f"{live_server.url}/")

    page.click("nav >> text=Loops")
    page.click("#loop-import")
    page.set_input_files("#import-file", str(point_list(tmp_path)))
    page.click("#import-submit")
    page.wait_for_selector("#import-result")
    assert "5 loops created" in page.inner_text("#import-result")

    start = timezone.now().replace(second=0, microsecond=0) - timedelta(days=8)
    for k, (name, kind) in enumerate(KINDS.items()):
        loop = Loop.objects.get(name=name)
        csv = loop_synthetic.write_csv(
            tmp_path / f"{kind}-{k}.csv",
            loop_synthetic.simulate(kind, days=7, seed=k),
            points={"y": f"P{k}.T", "u": f"P{k}.u", "r": f"P{k}.Tsp"},
            start=start,
        )
        page.goto(f"{live_server.url}/loops/{loop.pk}/")
        page.set_input_files("#trend-file", str(csv))
        page.click("#trend-submit")
        page.wait_for_selector("#loop-trends tr[data-state='pending']")
        # The worker's task, run here: this test's worker would run the scheduled plans too
        # (the task's path through a worker: tests/webapp/test_loop_drops.py).
        take_health.apply(args=(LoopTrend.objects.get(loop=loop).pk,))
        page.wait_for_selector("#loop-trends tr[data-state='done']")  # the page reloads itself
        assert page.locator("#loop-health table.plain").count() == 1

    page.goto(f"{live_server.url}/loops/?site={site}")
    first = page.locator("#league-table tbody tr").first
    assert "AHU-2 heater" in first.inner_text()
    assert first.locator(".loop-status").inner_text() == "needs attention"
    assert "3 of 5 loops need attention." in page.inner_text("#portfolio-summary")

    page.click("#league-report")
    report = page.inner_text("#portfolio-report")
    assert "AHU-2 heater" in report.split("What needs attention first")[1].splitlines()[1]
    assert "oscillates" in report

    # a week and a day on: every loop is due by its schedule (no assessment yet: the bundled
    # type's plan); the runs are queued for the workers
    later = timezone.now() + timedelta(days=8)
    started = check_loops.apply(kwargs={"now": later.isoformat()}).get()["started"]
    purge_queue()  # no worker in this test: the plans stay unrun
    assert len(started) == 5
    loop = Loop.objects.get(name="AHU-2 heater")
    assert LoopAssessment.objects.get(loop=loop).trigger == Trigger.SCHEDULE

    page.goto(f"{live_server.url}/loops/{loop.pk}/")
    assert "Every N days" in page.inner_text("#loop-runs")
    applied_at = start + timedelta(days=7, minutes=30)  # after the week's trend
    page.fill("#applied-form input[name=kp]", "3")
    page.fill("#applied-form input[name=ti]", "1200")
    page.fill("#applied-form input[name=applied_at]", applied_at.isoformat())
    page.fill("#applied-form input[name=note]", "retuned after the league")
    page.click("#applied-submit")
    page.wait_for_selector(".applied")
    change = ParameterChange.objects.get(loop=loop)
    assert change.after["kp"] == 3.0 and change.recorded_by == people_tx.engineer
    assert change.applied_at == applied_at
    text = page.inner_text("#loop-changes")
    assert "Kp 8.000 → 3.000" in text and "before (oscillating-1.csv)" in text
    assert "after (no trend yet)" in text

    # the next trend, after the change, is shown beside the one before
    after = loop_synthetic.write_csv(
        tmp_path / "after.csv",
        loop_synthetic.simulate("fine", days=0.5, seed=9),
        points={"y": "P1.T", "u": "P1.u", "r": "P1.Tsp"},
        start=applied_at + timedelta(hours=1),
    )
    page.set_input_files("#trend-file", str(after))
    page.click("#trend-submit")
    page.wait_for_selector("#loop-trends tr[data-state='pending']")
    take_health.apply(args=(LoopTrend.objects.filter(loop=loop).latest("created_at").pk,))
    page.wait_for_selector("text=after (after.csv)")
    row = page.locator(".before-after tr", has_text="oscillation index")
    before_value, after_value = (float(x) for x in row.locator("td").all_inner_texts())
    assert before_value > 0.5 > after_value
