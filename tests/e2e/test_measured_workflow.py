"""A calibration through the API on a real worker and the real Redis: upload and map the
synthetic trend, start, poll the progress to 100 %, read the fit, store the model version,
and run an assessment on that version, which runs the FMU with the calibrated values."""

from __future__ import annotations

import copy
import time

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile

from assessment.measured import synthetic
from models.registry import system_type
from tests.e2e.test_kills import LONG_SCREENING
from tests.e2e.test_workflow import api_for, worker  # noqa: F401 - worker: the fixture
from tests.webapp.harness import fmu_bytes, make_system_model, wait_for
from tests.webapp.test_measured import CAL_MAPPING, calibration_request
from webapp.assessments import workflow
from webapp.assessments.models import Assessment

pytestmark = [pytest.mark.redis, pytest.mark.django_db(transaction=True)]


def test_calibration_task_reports_progress_and_its_version_is_assessed(
    people_tx,
    worker,  # noqa: F811 - the fixture imported above
    tmp_path,
):
    problem = synthetic.reheater_problem(tmp_path, hours=4.0, step=60.0)
    site = people_tx.site_a
    model = make_system_model(site, people_tx.engineer, name="Reheater", data=fmu_bytes("reheater"))
    api = api_for(people_tx.engineer)
    r = api.post(
        "/api/trends/",
        {
            "site": site.pk,
            "system_model": model.pk,
            "file": SimpleUploadedFile("trend.csv", problem["trend"].read_bytes()),
            "timezone": "Europe/Berlin",
            "change_of_value": ["valve"],
        },
        format="multipart",
    )
    assert r.status_code == 201, r.json()
    trend = r.json()["id"]
    r = api.put(f"/api/trends/{trend}/mapping/", {"mapping": CAL_MAPPING}, format="json")
    assert r.status_code == 200, r.json()
    r = api.post(
        "/api/calibrations/",
        # Morris screening on request: the default path ends in well under a second, too
        # quickly to see its bar between 0 and 100 %.
        {"trend": trend, "request": {**calibration_request(problem), **LONG_SCREENING}},
        format="json",
    )
    assert r.status_code == 201, r.json()
    pk = r.json()["id"]

    seen = []
    for _ in range(3000):
        p = api.get(f"/api/calibrations/{pk}/progress/").json()
        seen.append((p["status"], p["percent"]))
        if p["status"] in ("done", "failed"):
            break
        time.sleep(0.1)
    assert seen[-1] == ("done", 100.0), (seen[-5:], worker.log()[-3000:])
    percents = [pc for _, pc in seen]
    assert percents == sorted(percents)  # the bar never runs back
    assert any(st == "running" and 0 < pc < 100 for st, pc in seen), seen

    result = api.get(f"/api/calibrations/{pk}/result/").json()
    for row in result["recovery"]:
        if row["identifiable"]:
            assert row["value"] == pytest.approx(problem["true"][row["name"]], rel=0.05), row
    version = api.post(f"/api/calibrations/{pk}/version/").json()
    assert version["version"] == 2 and version["parent"] == model.pk

    config = copy.deepcopy(system_type("reheater-pump-loop"))
    config["system"].pop("model")
    config["doe"]["n_scenarios"] = 2
    config["controller"] = {"type": "pid", "kp": 1.2, "ti": 130.0, "td": 0.0}
    config["name"] = "pump loop on the calibrated reheater"
    r = api.post(
        "/api/assessments/",
        {"site": site.pk, "system_model": version["id"], "config": config, "start": True},
        format="json",
    )
    assert r.status_code == 201, r.json()
    # The plan resolves the config the scenarios run: the version's FMU with its values.
    a = wait_for(
        lambda: Assessment.objects.filter(pk=r.json()["id"], resolved_config__isnull=False).first(),
        timeout=300,
        interval=0.2,
        what="the assessment's plan",
    )
    workflow.cancel(a)  # the scenarios themselves are the assessment workflow's tests
    assert a.system_model_id == version["id"]
    assert a.fmu_sha256 == model.sha256
    used = a.resolved_config["system"]["parameters"]
    own = config["system"]["parameters"]  # the loop's own parameters stay the config's
    for name, value in version["parameters"].items():
        expected = own.get(name, value)  # the version keeps what the calibration held fixed
        assert used[name] == pytest.approx(expected, rel=1e-12), name
    assert used["valve_control"] == 1
    results = api.get(f"/api/assessments/{a.pk}/results/")
    assert results.json()["model_version"]["version"] == 2
