"""The Celery workflow end to end: a real worker process, the real Redis, the real pipeline.

plan -> chord(scenario batches) -> summarize; each scenario stored as it finishes; cancel; a
scenario that fails shows its reason; the stored results equal the pipeline run in-process.
"""

from __future__ import annotations

import io
import zipfile

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from rest_framework.authtoken.models import Token
from rest_framework.test import APIClient

from assessment import pipeline
from tests.webapp.harness import (
    Worker,
    fmu_bytes,
    fopdt_config,
    make_system_model,
    purge_queue,
    wait_for,
)
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status

pytestmark = [pytest.mark.redis, pytest.mark.django_db(transaction=True)]


@pytest.fixture(scope="module")
def worker(django_db_setup, django_db_blocker):
    purge_queue()
    w = Worker(concurrency=2).start()
    yield w
    w.stop()


def api_for(user) -> APIClient:
    token, _ = Token.objects.get_or_create(user=user)
    api = APIClient()
    api.credentials(HTTP_AUTHORIZATION=f"Token {token.key}")
    return api


def wait_done(pk: int, timeout: float = 120.0) -> Assessment:
    def finished():
        a = Assessment.objects.get(pk=pk)
        return a if a.status in (Status.DONE, Status.FAILED, Status.CANCELLED) else None

    return wait_for(finished, timeout=timeout, interval=0.2, what=f"assessment {pk} to finish")


def test_api_run_completes_and_matches_the_pipeline(people_tx, worker):
    api = api_for(people_tx.engineer)
    # The suggestion's checks at their defaults: batches big enough to fan out to helpers.
    config = fopdt_config(6, lean=False)
    created = api.post(
        "/api/assessments/",
        {"site": people_tx.site_a.pk, "config": config, "start": True},
        format="json",
    )
    assert created.status_code == 201, created.json()
    a = wait_done(created.json()["id"])
    assert a.status == Status.DONE, (a.error, worker.log()[-3000:])

    # Every planned scenario is stored once, and equals the pipeline run in this process
    # (with the references the summary's cross-check replaced).
    plan = pipeline.plan(config)
    results = [pipeline.run_scenario(plan["config"], s) for s in plan["scenarios"]]
    expected_summary = pipeline.summarize(plan["config"], results)
    rows = list(ScenarioResult.objects.filter(assessment=a).order_by("index"))
    assert [r.index for r in rows] == list(range(6))
    for row, scenario, expected in zip(rows, plan["scenarios"], results, strict=True):
        assert row.parameters == scenario["parameters"]
        assert row.status == expected["status"] == "ok"
        assert row.eta == pytest.approx(expected["eta"], rel=1e-9)
        assert row.kpi_tested["itae"] == pytest.approx(expected["tested"]["kpis"]["itae"], rel=1e-9)
        assert row.reference["kp"] == pytest.approx(expected["reference"]["kp"], rel=1e-9)
        assert row.reference["beaten_by"] == expected["reference"]["beaten_by"]
    assert a.summary["worst_cases"] == expected_summary["worst_cases"]
    assert a.summary["suggestion"]["kp"] == pytest.approx(
        expected_summary["suggestion"]["kp"], rel=1e-9
    )
    # The summary's batches went out in chunks (webapp.assessments.fanout): whoever ran them,
    # the summary is the one computed here in one process.
    assert a.summary["falsification"] == expected_summary["falsification"]
    assert a.summary["holdout"] == expected_summary["holdout"]
    assert "chunks, " in worker.log() and "run by helpers" in worker.log()

    # The API reports it as done with all scenarios, and serves time series at full resolution.
    detail = api.get(f"/api/assessments/{a.pk}/").json()
    assert detail["status"] == "done" and detail["progress"]["n_done"] == 6
    assert detail["progress"]["percent"] == 100.0
    series = api.get(f"/api/assessments/{a.pk}/scenarios/0/timeseries/").json()
    n_steps = (900 - 300) / 1.0
    assert len(series["tested"]["t"]) == n_steps + 1
    csv_text = api.get(f"/api/assessments/{a.pk}/kpis/?format=csv").content.decode()
    assert len(csv_text.strip().splitlines()) == 1 + 6


def test_cancel_stops_the_remaining_scenarios(people_tx, worker):
    # 60 scenarios with a costlier optimiser: long enough to cancel in the middle.
    config = fopdt_config(60, evaluations=150)
    a = Assessment.objects.create(site=people_tx.site_a, name="to cancel", config=config)
    workflow.start(a)
    wait_for(
        lambda: ScenarioResult.objects.filter(assessment=a).count() >= 2,
        timeout=60,
        what="the first scenarios",
    )
    assert workflow.cancel(a)

    # In-flight scenarios may still land; then nothing more.
    def settled():
        n = ScenarioResult.objects.filter(assessment=a).count()
        import time

        time.sleep(1.0)
        return n if ScenarioResult.objects.filter(assessment=a).count() == n else None

    n_final = wait_for(settled, timeout=30, what="the run to stop")
    a.refresh_from_db()
    assert a.status == Status.CANCELLED and a.summary is None
    assert n_final < 60


def _broken_binary_fmu() -> bytes:
    """The FOPDT FMU with its Linux binary replaced by bytes that are no shared library."""
    src = zipfile.ZipFile(io.BytesIO(fmu_bytes()))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename.startswith("binaries/") and info.filename.endswith(".so"):
                data = b"this is not a shared library\n" * 10
            dst.writestr(info, data)
    return out.getvalue()


def test_a_binary_that_cannot_load_fails_the_plan_with_its_reason(people_tx, worker):
    model = make_system_model(people_tx.site_a, people_tx.engineer, data=_broken_binary_fmu())
    config = fopdt_config(2)
    config["system"] = {"y": "y", "u": "u"}
    a = Assessment.objects.create(
        site=people_tx.site_a, name="broken", config=config, system_model=model
    )
    workflow.start(a)
    a = wait_done(a.pk, timeout=60)
    assert a.status == Status.FAILED and not ScenarioResult.objects.filter(assessment=a).exists()
    assert "cannot be loaded" in a.error["message"]


def test_a_failing_scenario_shows_its_reason(people_tx, worker, tmp_path):
    from tests.fmus import build_test_fmu

    tank = build_test_fmu("tank", tmp_path).read_bytes()  # overflows in every scenario's run
    model = make_system_model(people_tx.site_a, people_tx.engineer, data=tank)
    config = fopdt_config(2)
    config["system"] = {"y": "level", "u": "u", "parameters": {"h_max": 1.25}}
    config["doe"]["disturbances"] = [{"variable": "q_in", "function": "constant", "value": 0.005}]
    a = Assessment.objects.create(
        site=people_tx.site_a, name="broken", config=config, system_model=model
    )
    workflow.start(a)
    a = wait_done(a.pk, timeout=60)
    rows = list(ScenarioResult.objects.filter(assessment=a))
    assert len(rows) == 2 and all(r.status == "failed" for r in rows)
    assert all(r.error and r.error["message"] for r in rows)
    assert a.summary["n_failed"] == 2
    from django.test import Client

    c = Client()
    c.force_login(people_tx.engineer)
    page = c.get(f"/assessments/{a.pk}/").content.decode()
    assert rows[0].error["message"].split(":")[0] in page


# A measured disturbance: a ramp down, then back up, then a step (s, model units).
TREND = "time,d_meas\n0,0\n300,0\n450,-1.5\n600,1.0\n601,2.0\n900,2.0\n"


def test_an_uploaded_series_runs_end_to_end_through_the_api(people_tx, worker, tmp_path):
    """Uploaded through the API, named by id, run by the worker: the results of the same
    config run in this process on the same file given by path."""
    api = api_for(people_tx.engineer)
    uploaded = api.post(
        "/api/series/",
        {"site": people_tx.site_a.pk, "file": SimpleUploadedFile("trend.csv", TREND.encode())},
        format="multipart",
    )
    assert uploaded.status_code == 201, uploaded.json()
    config = fopdt_config(3)
    measured = {"variable": "d", "function": "csv", "column": "d_meas"}
    config["doe"]["disturbances"] = [{**measured, "series": uploaded.json()["id"]}]
    created = api.post(
        "/api/assessments/",
        {"site": people_tx.site_a.pk, "config": config, "start": True},
        format="json",
    )
    assert created.status_code == 201, created.json()

    a = wait_done(created.json()["id"])
    assert a.status == Status.DONE, (a.error, worker.log()[-3000:])

    # The same config on the command line's terms: the file by path.
    (tmp_path / "trend.csv").write_text(TREND)
    local = fopdt_config(3)
    local["doe"]["disturbances"] = [{**measured, "file": str(tmp_path / "trend.csv")}]
    plan = pipeline.plan(local)
    rows = list(ScenarioResult.objects.filter(assessment=a).order_by("index"))
    assert len(rows) == 3
    results = [pipeline.run_scenario(plan["config"], s) for s in plan["scenarios"]]
    pipeline.summarize(plan["config"], results)  # its cross-check may replace references
    for row, expected in zip(rows, results, strict=True):
        assert row.status == expected["status"] == "ok"
        assert row.kpi_tested["itae"] == pytest.approx(expected["tested"]["kpis"]["itae"], rel=1e-9)
        assert row.eta == pytest.approx(expected["eta"], rel=1e-9)
    # The disturbance is the series: a constant one would give other KPIs.
    constant = fopdt_config(3)
    constant["doe"]["disturbances"] = [{"variable": "d", "function": "constant", "value": 0.0}]
    plan_c = pipeline.plan(constant)
    other = pipeline.run_scenario(plan_c["config"], plan_c["scenarios"][0])
    assert other["tested"]["kpis"]["itae"] != pytest.approx(rows[0].kpi_tested["itae"], rel=1e-3)
