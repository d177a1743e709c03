"""The loops of a site: records from pages, the API and a point list; trends with health
figures; the league, its downloads and the portfolio report; "applied"; the scheduler's
decisions with time moved on; who may see and change what."""

from __future__ import annotations

from datetime import timedelta

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.test import Client
from django.utils import timezone

from assessment.measured import loop_synthetic
from tests.webapp.harness import make_done_assessment
from webapp.loops import schedule, watching
from webapp.loops.models import Loop, LoopAssessment, LoopTrend, ParameterChange, Trigger

POINTS = {"y": "AHU1.T_supply", "u": "AHU1.pump", "r": "AHU1.T_supply_sp"}

HEADER = (
    "name,equipment,system,kp,ti,td,action,y_point,y_unit,u_point,u_unit,r_point,r_unit,"
    "disturbances,tags,band\n"
)
ROW = (
    "{n} fine,AHU-1 reheater,fopdt,8,900,0,direct,{p}.y,degC,{p}.u,%,{p}.r,degC,"
    "T_out [degC],heating;floor 1,0.5\n"
)


def client_for(user) -> Client:
    c = Client()
    c.force_login(user)
    return c


def csv_bytes(kind: str, tmp_path, points=POINTS, seed=0) -> bytes:
    path = loop_synthetic.write_csv(
        tmp_path / f"{kind}.csv",
        loop_synthetic.simulate(kind, days=2, seed=seed),
        points=points,
        start=timezone.now().replace(second=0, microsecond=0) - timedelta(days=3),
    )
    return path.read_bytes()


def make_loop(site, user, name="AHU-1 reheater pump", **extra) -> Loop:
    from webapp.loops import records

    raw = {
        "name": name,
        "equipment": "AHU-1",
        "system": "fopdt",
        "kp": 8,
        "ti": 900,
        "y_point": POINTS["y"],
        "y_unit": "degC",
        "u_point": POINTS["u"],
        "r_point": POINTS["r"],
        "tags": "heating",
        **extra,
    }
    return records.create(raw, site, user)


def attach(loop, kind, tmp_path, user, seed=0):
    """A trend attached as the pages do, its figures taken as the worker's task takes them
    (the task's own path through a worker: tests/webapp/test_loop_drops.py)."""
    data = csv_bytes(kind, tmp_path, seed=seed)
    row = watching.attach_upload(loop, SimpleUploadedFile(f"{kind}.csv", data), user)
    assert row.state == "pending"
    return watching.take_figures(row.pk)


# --------------------------------------------------------------------------- the record


def test_engineer_creates_a_loop_in_the_page_with_vendor_terms_shown(people):
    c = client_for(people.engineer)
    r = c.post(
        f"/loops/new/?site={people.site_a.pk}",
        {
            "site": people.site_a.pk,
            "name": "Zone 3",
            "kp": "4",
            "ti": "600",
            "td": "0",
            "action": "reverse",
            "u_min": "0",
            "u_max": "100",
            "y_point": "Z3.T",
            "r_point": "Z3.Tsp",
            "disturbances": "T_out [degC]; solar [W/m2]",
            "tags": "cooling; floor 3",
            "band": "1",
        },
    )
    loop = Loop.objects.get(name="Zone 3")
    assert r.status_code == 302 and r["Location"] == f"/loops/{loop.pk}/"
    assert loop.controller["action"] == "reverse" and loop.tags == ["cooling", "floor 3"]
    assert loop.points["disturbances"] == [
        {"name": "T_out", "unit": "degC"},
        {"name": "solar", "unit": "W/m2"},
    ]
    page = c.get(f"/loops/{loop.pk}/").content.decode()
    assert "Xp" in page and "25.00 K" in page  # 100 % / 4 %/K


def test_a_form_with_bad_fields_names_each(people):
    c = client_for(people.engineer)
    r = c.post(
        f"/loops/new/?site={people.site_a.pk}",
        {"site": people.site_a.pk, "name": "", "kp": "-1", "y_point": ""},
    )
    text = r.content.decode()
    assert r.status_code == 200
    assert "name: is required" in text and "kp: must be a number &gt; 0" in text
    assert "y_point: is required" in text and not Loop.objects.exists()


def test_point_list_creates_the_valid_rows_and_names_the_bad_ones(people):
    text = HEADER + ROW.format(n="L1", p="A") + ROW.format(n="L2", p="B")
    text += "L3,,nosuchtype,8,900,0,direct,C.y,,,,C.r,,,,\n"  # unknown system type
    text += "L4,,,abc,900,0,sideways,D.y,,,,D.r,,,,\n"  # kp and action
    text += "L1 fine,,,8,900,0,direct,E.y,,,,E.r,,,,\n"  # a name twice
    c = client_for(people.engineer)
    r = c.post(
        "/loops/import/",
        {"site": people.site_a.pk, "file": SimpleUploadedFile("points.csv", text.encode())},
    )
    page = r.content.decode()
    assert sorted(Loop.objects.values_list("name", flat=True)) == ["L1 fine", "L2 fine"]
    assert "line 4 (L3): system unknown system type" in page
    assert "line 5 (L4): kp must be a number, got &#x27;abc&#x27;; action must be direct" in page
    assert "line 6 (L1 fine): name a loop named" in page


def test_point_list_with_an_unknown_column_is_refused_at_line_1(people):
    from webapp.loops.records import import_point_list

    created, failed = import_point_list("name,kp,colour\nA,1,red\n", people.site_a, None)
    assert created == [] and failed[0]["line"] == 1 and "colour" in failed[0]["errors"]["header"]


def test_api_creates_imports_and_reads_loops(people):
    c = client_for(people.engineer)
    r = c.post(
        "/api/loops/",
        {
            "site": people.site_a.pk,
            "name": "API loop",
            "kp": 2,
            "ti": 300,
            "y_point": "X.y",
            "r_point": "X.r",
        },
        content_type="application/json",
    )
    assert r.status_code == 201, r.content
    assert r.json()["vendor"]["xp"] == pytest.approx(50.0)
    r = c.post(
        "/api/loops/",
        {"site": people.site_a.pk, "name": "bad", "kp": 0},
        content_type="application/json",
    )
    assert r.status_code == 400 and set(r.json()) >= {"kp", "y_point"}
    text = HEADER + ROW.format(n="M", p="M")
    r = c.post(
        "/api/loops/import/",
        {"site": people.site_a.pk, "file": SimpleUploadedFile("p.csv", text.encode())},
    )
    assert r.status_code == 201 and r.json()["created"][0]["name"] == "M fine"
    names = [lp["name"] for lp in c.get(f"/api/loops/?site={people.site_a.pk}").json()["results"]]
    assert sorted(names) == ["API loop", "M fine"]


# --------------------------------------------------------------------------- trends and health


def test_a_trend_attached_in_the_page_gets_health_figures(people, tmp_path):
    loop = make_loop(people.site_a, people.engineer)
    c = client_for(people.engineer)
    data = csv_bytes("oscillating", tmp_path)
    r = c.post(f"/loops/{loop.pk}/trends/", {"file": SimpleUploadedFile("osc.csv", data)})
    assert r.status_code == 302
    row = LoopTrend.objects.get(loop=loop)
    assert row.state == "pending" and row.health is None
    assert 'data-state="pending"' in c.get(f"/loops/{loop.pk}/").content.decode()
    row = watching.take_figures(row.pk)  # the worker's task
    assert row.health["oscillating"] and row.health["hours"] == pytest.approx(48.0, abs=0.1)
    assert (row.stop - row.start).total_seconds() == pytest.approx(48 * 3600 - 60)
    assert "(oscillating)" in c.get(f"/loops/{loop.pk}/").content.decode()


def test_a_trend_without_the_loops_point_fails_with_the_point_named(people, tmp_path):
    loop = make_loop(people.site_a, people.engineer, name="Other", y_point="Z9.T")
    c = client_for(people.engineer)
    data = csv_bytes("fine", tmp_path)
    r = c.post(f"/loops/{loop.pk}/trends/", {"file": SimpleUploadedFile("f.csv", data)})
    assert r.status_code == 302
    row = watching.take_figures(LoopTrend.objects.get(loop=loop).pk)
    assert row.state == "failed" and "Z9.T" in row.error["message"] and row.health is None
    page = c.get(f"/loops/{loop.pk}/").content.decode()
    assert 'data-state="failed"' in page and "Z9.T" in page


def test_api_attaches_a_trend(people, tmp_path):
    loop = make_loop(people.site_a, people.engineer)
    c = client_for(people.engineer)
    r = c.post(
        f"/api/loops/{loop.pk}/trends/",
        {"file": SimpleUploadedFile("s.csv", csv_bytes("saturated", tmp_path))},
    )
    assert r.status_code == 201 and r.json()["state"] == "pending"
    watching.take_figures(r.json()["id"])  # the worker's task
    (got,) = client_for(people.viewer).get(f"/api/loops/{loop.pk}/trends/").json()
    assert got["state"] == "done" and got["health"]["saturated"] > 0.5


# --------------------------------------------------------------------------- the league


@pytest.fixture
def four_loops(people, tmp_path):
    loops = {}
    for k, kind in enumerate(("fine", "sluggish", "oscillating", "saturated")):
        loop = make_loop(
            people.site_a,
            people.engineer,
            name=f"Loop {kind}",
            tags="heating" if k % 2 else "cooling",
        )
        attach(loop, kind, tmp_path, people.engineer, seed=k)
        loops[kind] = loop
    make_loop(people.site_a, people.engineer, name="Loop without data", tags="")
    return loops


def test_the_league_ranks_the_oscillating_loop_first(people, four_loops):
    c = client_for(people.viewer)
    data = c.get(f"/loops/league.json?site={people.site_a.pk}").json()
    ranked = [(row["name"], row["status"]) for row in data["loops"]]
    assert ranked[0] == ("Loop oscillating", "needs attention")
    assert ("Loop fine", "fine") in ranked
    assert ranked[-1] == ("Loop without data", "not assessable")
    assert {n for n, s in ranked if s == "needs attention"} == {
        "Loop oscillating",
        "Loop saturated",
        "Loop sluggish",
    }
    page = c.get(f"/loops/?site={people.site_a.pk}").content.decode()
    assert "3 of 5 loops need attention." in page and data["rule"][:30] in page


def test_csv_and_json_carry_the_same_columns_and_rows(people, four_loops):
    import csv
    import io

    c = client_for(people.viewer)
    data = c.get(f"/loops/league.json?site={people.site_a.pk}").json()
    text = c.get(f"/loops/league.csv?site={people.site_a.pk}").content.decode()
    rows = list(csv.DictReader(io.StringIO(text)))
    assert list(rows[0]) == data["columns"]
    assert [r["name"] for r in rows] == [r["name"] for r in data["loops"]]
    assert float(rows[0]["oscillation_index"]) == pytest.approx(
        data["loops"][0]["oscillation_index"]
    )


def test_filters_by_tag_and_equipment(people, four_loops):
    c = client_for(people.viewer)
    data = c.get(f"/loops/league.json?site={people.site_a.pk}&tag=heating").json()
    assert {r["name"] for r in data["loops"]} == {"Loop sluggish", "Loop saturated"}
    data = c.get(f"/loops/league.json?site={people.site_a.pk}&equipment=nothing").json()
    assert data["loops"] == []


def test_the_portfolio_report_names_the_worst_with_the_verified_improvement(people, four_loops):
    done = make_done_assessment(people.site_a, people.engineer)
    LoopAssessment.objects.create(loop=four_loops["oscillating"], assessment=done)
    c = client_for(people.viewer)
    page = c.get(f"/loops/report/?site={people.site_a.pk}").content.decode()
    improvement = done.summary["verification"]["mean_improvement"]
    assert "3 of 5 loops need attention." in page
    assert "Fixing the worst 3 (Loop oscillating, " in page
    assert f"about {improvement:.0%}, as verified in simulation for 1 of them" in page
    assert "<strong>Loop oscillating</strong>" in page and "oscillates" in page


def test_a_loop_whose_data_is_old_is_stale(people, four_loops):
    from webapp.loops import league

    later = timezone.now() + timedelta(days=league.STALE_DAYS + 400)
    rows = league.league(people.site_a, now=later)
    assert {r["status"] for r in rows} == {"stale", "not assessable"}


# --------------------------------------------------------------------------- applied


def test_applied_records_the_change_and_shows_before_and_after(people, tmp_path):
    loop = make_loop(people.site_a, people.engineer)
    before = attach(loop, "oscillating", tmp_path, people.engineer)
    c = client_for(people.engineer)
    moment = before.stop + timedelta(minutes=30)
    r = c.post(
        f"/loops/{loop.pk}/applied/",
        {"kp": "8", "ti": "900", "applied_at": moment.isoformat(), "note": "retuned"},
    )
    assert r.status_code == 302
    change = ParameterChange.objects.get(loop=loop)
    assert change.before["kp"] == 8.0 and change.after["ti"] == 900.0
    assert change.recorded_by == people.engineer and change.applied_at == moment
    from assessment.measured.loop_synthetic import simulate, write_csv

    signals = simulate("fine", days=1)
    path = write_csv(
        tmp_path / "after.csv", signals, points=POINTS, start=moment + timedelta(hours=1)
    )
    after = watching.attach_upload(
        loop, SimpleUploadedFile("after.csv", path.read_bytes()), people.engineer
    )
    watching.take_figures(after.pk)
    page = c.get(f"/loops/{loop.pk}/").content.decode()
    assert "before (oscillating.csv)" in page and "after (after.csv)" in page
    from webapp.loops.applied import before_after

    ba = before_after(Loop.objects.get(pk=loop.pk), change)
    osc = next(r for r in ba["rows"] if r["label"] == "oscillation index")
    assert osc["before"] > 0.5 > osc["after"]


def test_applied_takes_an_assessments_suggestion(people):
    loop = make_loop(people.site_a, people.engineer)
    done = make_done_assessment(people.site_a, people.engineer)
    r = client_for(people.engineer).post(
        f"/api/loops/{loop.pk}/applied/", {"assessment": done.pk}, content_type="application/json"
    )
    assert r.status_code == 201, r.content
    loop.refresh_from_db()
    assert loop.controller["kp"] == pytest.approx(done.summary["suggestion"]["kp"])
    assert r.json()["source"] == f"suggestion of assessment {done.pk}"


# --------------------------------------------------------------------------- the scheduler


def test_nothing_is_due_until_time_moves_on(people):
    loop = make_loop(people.site_a, people.engineer, every_days=7)
    done = make_done_assessment(people.site_a, people.engineer)
    run = LoopAssessment.objects.create(loop=loop, assessment=done)
    now = run.created_at
    assert schedule.due(loop, now + timedelta(days=6)) is None
    assert schedule.due(loop, now + timedelta(days=7)) == Trigger.SCHEDULE


def test_a_change_or_a_new_trend_makes_a_loop_due(people, tmp_path):
    loop = make_loop(people.site_a, people.engineer)
    done = make_done_assessment(people.site_a, people.engineer)
    LoopAssessment.objects.create(loop=loop, assessment=done)
    now = timezone.now()
    assert schedule.due(loop, now) is None
    loop.on_new_trend = True
    loop.save()
    attach(loop, "fine", tmp_path, people.engineer)  # on_new_trend starts a run at once
    started = LoopAssessment.objects.filter(loop=loop, trigger=Trigger.TREND)
    assert started.count() == 1
    run = started.get()
    assert run.assessment.config["controller"]["kp"] == 8.0
    from webapp.loops import applied

    run.assessment.status = "done"
    run.assessment.save()
    applied.record(loop, {"kp": "5"}, people.engineer)
    assert schedule.due(loop, timezone.now()) == Trigger.CHANGE


def test_a_scheduled_run_reuses_the_last_config_with_the_current_parameters(people):
    loop = make_loop(people.site_a, people.engineer, every_days=1)
    done = make_done_assessment(people.site_a, people.engineer)
    LoopAssessment.objects.create(loop=loop, assessment=done)
    loop.controller = {**loop.controller, "kp": 3.5, "ti": 420.0}
    loop.save()
    later = timezone.now() + timedelta(days=2)
    started = schedule.run_due([loop], now=later)
    assert len(started) == 1 and started[0].trigger == Trigger.SCHEDULE
    config = started[0].assessment.config
    assert config["doe"] == done.config["doe"] and config["simulation"] == done.config["simulation"]
    assert config["controller"]["kp"] == 3.5 and config["controller"]["ti"] == 420.0
    assert started[0].created_at == later
    assert schedule.run_due([loop], now=later + timedelta(hours=1)) == []  # its run is active


def test_a_loop_held_by_another_check_is_left_to_it(people):
    loop = make_loop(people.site_a, people.engineer, every_days=1)
    assert schedule.claim(loop)  # another check holds it
    assert schedule.run_due([loop], now=timezone.now()) == []
    schedule.release(loop)
    assert [r.trigger for r in schedule.run_due([loop], now=timezone.now())] == [Trigger.SCHEDULE]
    assert Loop.objects.get(pk=loop.pk).claimed_until is None


def test_what_changed_between_two_runs_is_stored(people):
    loop = make_loop(people.site_a, people.engineer)
    first = make_done_assessment(people.site_a, people.engineer, name="first")
    second = make_done_assessment(people.site_a, people.engineer, name="second")
    LoopAssessment.objects.create(loop=loop, assessment=first)
    LoopAssessment.objects.create(loop=loop, assessment=second)
    assert schedule.record_changes(loop) == 2
    runs = list(loop.runs.order_by("created_at"))
    assert runs[0].changes == {}
    eta = first.summary["eta"]["mean"]
    assert runs[1].changes["eta_mean"] == [eta, second.summary["eta"]["mean"]]
    assert runs[1].changes["since"] == first.pk
    assert schedule.record_changes(loop) == 0


# --------------------------------------------------------------------------- who may


def loop_urls(loop) -> tuple[list[str], list[tuple[str, dict]]]:
    reads = [
        f"/loops/{loop.pk}/",
        f"/loops/{loop.pk}/edit/",
        f"/loops/?site={loop.site_id}",
        f"/loops/league.csv?site={loop.site_id}",
        f"/loops/league.json?site={loop.site_id}",
        f"/loops/report/?site={loop.site_id}",
        f"/loops/new/?site={loop.site_id}",
        f"/loops/import/?site={loop.site_id}",
        f"/api/loops/{loop.pk}/",
        f"/api/loops/{loop.pk}/trends/",
        f"/api/loops/{loop.pk}/applied/",
        f"/api/loops/league/?site={loop.site_id}",
    ]
    writes = [
        (f"/loops/{loop.pk}/edit/", {"name": "x"}),
        (f"/loops/{loop.pk}/trends/", {}),
        (f"/loops/{loop.pk}/applied/", {"kp": "1"}),
        (f"/loops/{loop.pk}/assess/", {}),
        (f"/loops/{loop.pk}/delete/", {}),
        (f"/loops/{loop.pk}/link/", {"assessment": "1"}),
        (f"/loops/new/?site={loop.site_id}", {"site": loop.site_id, "name": "x", "kp": "1"}),
        (f"/loops/import/?site={loop.site_id}", {"site": loop.site_id, "text": "name\nx\n"}),
        (f"/api/loops/{loop.pk}/trends/", {}),
        (f"/api/loops/{loop.pk}/applied/", {"kp": "1"}),
        (f"/api/loops/{loop.pk}/assess/", {}),
        (f"/api/loops/{loop.pk}/link/", {"assessment": "1"}),
    ]
    return reads, writes


def test_another_sites_users_get_404_on_every_loop_url(people):
    loop = make_loop(people.site_a, people.engineer)
    c = client_for(people.outsider)
    reads, writes = loop_urls(loop)
    for url in reads:
        assert c.get(url).status_code == 404, url
    for url, data in writes:
        assert c.post(url, data).status_code == 404, url
    assert c.delete(f"/api/loops/{loop.pk}/").status_code == 404
    assert (
        c.patch(
            f"/api/loops/{loop.pk}/", {"name": "x"}, content_type="application/json"
        ).status_code
        == 404
    )
    r = c.post(
        "/api/loops/",
        {"site": people.site_a.pk, "name": "x", "kp": 1, "y_point": "a"},
        content_type="application/json",
    )
    assert r.status_code == 400 and "site" in r.json()
    assert c.get(f"/api/loops/?site={people.site_a.pk}").json()["results"] == []


def test_a_viewer_reads_everything_and_changes_nothing(people, tmp_path):
    loop = make_loop(people.site_a, people.engineer)
    attach(loop, "fine", tmp_path, people.engineer)
    state = (Loop.objects.get().controller, LoopTrend.objects.count())
    c = client_for(people.viewer)
    reads, writes = loop_urls(loop)
    for url in reads:
        expected = (
            403
            if url.split("?")[0] in (f"/loops/{loop.pk}/edit/", "/loops/new/", "/loops/import/")
            else 200
        )
        assert c.get(url).status_code == expected, url
    for url, data in writes:
        assert c.post(url, data).status_code == 403, url
    assert c.delete(f"/api/loops/{loop.pk}/").status_code == 403
    assert (
        c.patch(
            f"/api/loops/{loop.pk}/", {"name": "x"}, content_type="application/json"
        ).status_code
        == 403
    )
    r = c.post(
        "/api/loops/",
        {"site": people.site_a.pk, "name": "x", "kp": 1, "y_point": "a"},
        content_type="application/json",
    )
    assert r.status_code == 403
    assert (Loop.objects.get().controller, LoopTrend.objects.count()) == state
    assert Loop.objects.get().name == loop.name and not ParameterChange.objects.exists()
    assert not LoopAssessment.objects.exists()
    page = c.get(f"/loops/{loop.pk}/").content.decode()
    assert 'id="applied-form"' not in page and 'id="trend-form"' not in page


def test_editing_a_loops_band_takes_its_trends_figures_again(people, tmp_path):
    loop = make_loop(people.site_a, people.engineer)
    row = attach(loop, "fine", tmp_path, people.engineer)
    narrow = row.health["outside_band"]
    c = client_for(people.engineer)
    values = {**records_flat(loop), "band": "0.01", "equipment": "AHU-1 new"}
    r = c.post(f"/loops/{loop.pk}/edit/", values)
    assert r.status_code == 302
    loop.refresh_from_db()
    row.refresh_from_db()
    assert row.state == "pending"
    row = watching.take_figures(row.pk)  # the worker's task
    assert loop.band == 0.01 and loop.equipment == "AHU-1 new"
    assert loop.controller["kp"] == 8.0  # parameters change only by a recorded change
    assert row.health["outside_band"] > narrow


def records_flat(loop) -> dict:
    from webapp.loops.records import flat

    return {k: v for k, v in flat(loop).items() if v is not None}


def test_an_assessment_made_before_is_linked_to_the_loop_and_repeated(people):
    loop = make_loop(people.site_a, people.engineer, every_days=1)
    done = make_done_assessment(people.site_a, people.engineer)
    other = make_done_assessment(people.site_b, people.outsider, name="elsewhere")
    c = client_for(people.engineer)
    c.post(f"/loops/{loop.pk}/link/", {"assessment": other.pk})
    assert not LoopAssessment.objects.exists()  # another site's assessment is none of its own
    c.post(f"/loops/{loop.pk}/link/", {"assessment": done.pk})
    run = LoopAssessment.objects.get(loop=loop)
    assert run.assessment == done and run.created_at == done.created_at
    assert done.name in c.get(f"/loops/{loop.pk}/").content.decode()
    r = c.post(
        f"/api/loops/{loop.pk}/link/", {"assessment": done.pk}, content_type="application/json"
    )
    assert r.status_code == 400 and "belongs to a loop already" in r.json()["assessment"][0]
    started = schedule.run_due([loop], now=timezone.now() + timedelta(days=1))
    assert started[0].assessment.config["doe"] == done.config["doe"]
