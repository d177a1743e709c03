"""Trends in by the drop folder and the worker: CSVs dropped into a site's folder are attached
to their loops by file name with their health figures, each file's error reported beside it;
a trend attached through the API is pending until a real worker has taken its figures."""

from __future__ import annotations

import io
import os
import time

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.core.management import call_command

from tests.webapp.harness import Worker, purge_queue, wait_for
from tests.webapp.test_loops import POINTS, client_for, csv_bytes, make_loop
from tests.webapp.test_measured import api_for
from webapp.loops import dropfolder
from webapp.loops.models import LoopTrend


def _drop(folder, name: str, data: bytes, *, age: float = 60.0):
    path = folder / name
    path.write_bytes(data)
    then = time.time() - age
    os.utime(path, (then, then))
    return path


def test_dropped_trends_go_to_their_loops_by_name_and_each_error_is_said(people, tmp_path):
    site, other = people.site_a, people.site_b
    short = make_loop(site, people.engineer, name="AHU-1 heater")
    pump = make_loop(site, people.engineer, name="AHU-1 heater pump")
    make_loop(other, people.outsider, name="Zone 9")
    root = tmp_path / "drops"
    dropfolder.site_folders(root, make=True)
    a, b = root / "Site A", root / "Site B"
    assert a.is_dir() and b.is_dir()
    oscillating = csv_bytes("oscillating", tmp_path)
    _drop(a, "AHU-1 heater pump 2026-10-25.csv", oscillating)  # the longer name wins
    _drop(a, "ahu-1 HEATER_week.csv", csv_bytes("fine", tmp_path, seed=1))
    _drop(a, "AHU-1 heater pump again.csv", oscillating)  # the same bytes again
    _drop(a, "Zone 9.csv", oscillating)  # a loop of another site
    other_points = {**POINTS, "y": "Z9.T"}
    _drop(a, "AHU-1 heater_bad.csv", csv_bytes("fine", tmp_path, points=other_points))
    _drop(a, "notes.txt", b"not a trend")
    _drop(a, "AHU-1 heater now.csv", oscillating, age=0.0)  # may still be being written
    (root / "Nowhere").mkdir()

    out, err = io.StringIO(), io.StringIO()
    call_command("droptrends", str(root), "--once", "--settle", "5", stdout=out, stderr=err)

    rows = {r.original_filename: r for r in LoopTrend.objects.all()}
    assert set(rows) == {"AHU-1 heater pump 2026-10-25.csv", "ahu-1 HEATER_week.csv"}
    osc, fine = rows["AHU-1 heater pump 2026-10-25.csv"], rows["ahu-1 HEATER_week.csv"]
    assert (osc.loop, fine.loop) == (pump, short)
    assert osc.state == fine.state == "done"
    assert osc.health["oscillating"] and not fine.health["oscillating"]
    assert osc.uploaded_by is None and osc.start is not None

    imported = sorted(p.name.split("-", 1)[1] for p in (a / "imported").iterdir())
    assert imported == ["AHU-1 heater pump 2026-10-25.csv", "ahu-1 HEATER_week.csv"]
    reasons = {
        p.name.split("-", 1)[1].removesuffix(".error.txt"): p.read_text().strip()
        for p in (a / "failed").glob("*.error.txt")
    }
    assert set(reasons) == {"AHU-1 heater pump again.csv", "Zone 9.csv", "AHU-1 heater_bad.csv"}
    assert reasons["AHU-1 heater pump again.csv"].startswith("already attached to AHU-1 heater")
    assert reasons["Zone 9.csv"].startswith("no loop of Site A")
    assert "loops: AHU-1 heater, AHU-1 heater pump" in reasons["Zone 9.csv"]
    assert POINTS["y"] in reasons["AHU-1 heater_bad.csv"]  # the loop's point it lacks
    assert len(list((a / "failed").glob("*-Zone 9.csv"))) == 1  # the file beside its reason
    assert sorted(p.name for p in a.glob("*.*")) == ["AHU-1 heater now.csv", "notes.txt"]

    said = out.getvalue().splitlines()
    assert "imported: Site A/ahu-1 HEATER_week.csv -> loop AHU-1 heater" in "\n".join(said)
    errors = err.getvalue()
    for name in reasons:
        assert f"failed: Site A/{name}: {reasons[name]}" in errors
    assert "no site named 'Nowhere'" in errors

    # the next scan takes the file once it has stood still
    os.utime(a / "AHU-1 heater now.csv", (time.time() - 60, time.time() - 60))
    (late,) = [o for o in dropfolder.scan(root) if o.file]
    assert late.error is None and late.loop == "AHU-1 heater"
    assert LoopTrend.objects.get(pk=late.trend).original_filename == "AHU-1 heater now.csv"


@pytest.mark.redis
@pytest.mark.django_db(transaction=True)
def test_a_worker_takes_the_health_figures_of_a_trend_attached_through_the_api(people_tx, tmp_path):
    loop = make_loop(people_tx.site_a, people_tx.engineer)
    purge_queue()
    worker = Worker(concurrency=1).start()
    try:
        r = api_for(people_tx.engineer).post(
            f"/api/loops/{loop.pk}/trends/",
            {"file": SimpleUploadedFile("osc.csv", csv_bytes("oscillating", tmp_path))},
        )
        assert r.status_code == 201 and r.json()["state"] == "pending", r.json()
        row = wait_for(
            lambda: LoopTrend.objects.filter(pk=r.json()["id"], health__isnull=False).first(),
            timeout=120,
            interval=0.2,
            what="the worker's health figures",
        )
        assert row.state == "done" and row.health["oscillating"], worker.log()[-2000:]
        page = client_for(people_tx.viewer).get(f"/loops/{loop.pk}/").content.decode()
        assert f'data-trend="{row.pk}" data-state="done"' in page
        assert 'http-equiv="refresh"' not in page  # nothing pending: no reload
    finally:
        worker.stop()
