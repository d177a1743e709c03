"""A calibration on an FMU that crashes or hangs: its simulations run in a sandbox like a
scenario's, so the fault fails the calibration with the reason and the worker process goes on
(a real worker, the real Redis, the faulty C FMU of tests/assessment/faulty, a trend uploaded
and mapped through the API)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile

from tests.assessment import faulty
from tests.e2e.test_workflow import api_for
from tests.webapp.harness import TMP, Worker, make_system_model, purge_queue, wait_for
from webapp.measured.models import Calibration

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]

STALL_S = 2  # the sandbox's limit of no progress (s): a hang is found after this long
T_FAULT = 600.0  # the FMU's fault from this time of each simulation on (s)


@pytest.fixture(scope="module")
def worker(django_db_setup, django_db_blocker):
    purge_queue()
    w = Worker(concurrency=1, extra_env={"LOOPCHECK_SANDBOX_STALL_S": str(STALL_S)}).start()
    yield w
    w.stop()


def trend_csv(hours: float = 3.0, step: float = 60.0) -> bytes:
    """u stepped from 20 to 60 % after 30 min, y of the FOPDT model (K = 1 K/%, T = 60 s,
    L = 10 s) sampled every ``step``; d = 0."""
    t0 = datetime(2026, 1, 5, tzinfo=UTC)
    lines, y = ["time,u [%],d [K],y [K]"], 20.0
    for k in range(int(hours * 3600 / step)):
        t = k * step
        u = 20.0 if t < 1800 else 60.0
        lines.append(f"{(t0 + timedelta(seconds=t)).isoformat()},{u},0,{y:.6f}")
        u_late = 20.0 if t + step - 10 < 1800 else 60.0  # the input after the dead time
        y = u_late + (y - u_late) * 2.718281828459045 ** (-step / 60.0)
    return ("\n".join(lines) + "\n").encode()


@pytest.fixture()
def trend(people_tx):
    fmu = faulty.build(TMP / "faulty")
    site = people_tx.site_a
    model = make_system_model(site, people_tx.engineer, name="faulty", data=fmu.read_bytes())
    api = api_for(people_tx.engineer)
    r = api.post(
        "/api/trends/",
        {
            "site": site.pk,
            "system_model": model.pk,
            "file": SimpleUploadedFile("faulty.csv", trend_csv()),
        },
        format="multipart",
    )
    assert r.status_code == 201, r.json()
    pk = r.json()["id"]
    mapping = {p: {"variable": p, "unit": unit} for p, unit in (("u", "%"), ("d", "K"), ("y", "K"))}
    r = api.put(f"/api/trends/{pk}/mapping/", {"mapping": mapping}, format="json")
    assert r.status_code == 200, r.json()
    return api, pk


def calibrate(api, trend: int, fault: int) -> Calibration:
    request = {
        "parameters": {"fault": fault, "fault_time": T_FAULT},
        "warmup": 300,
        "goals": [{"name": "y", "measured": "y", "simulated": "y"}],
        "tuners": [{"name": "K", "bounds": [0.5, 2.0], "start": 0.8}],
    }
    r = api.post("/api/calibrations/", {"trend": trend, "request": request}, format="json")
    assert r.status_code == 201, r.json()
    return wait_for(
        lambda: Calibration.objects.filter(
            pk=r.json()["id"], status__in=("done", "failed", "cancelled")
        ).first(),
        timeout=60,
        what="the calibration to end",
    )


@pytest.mark.parametrize(
    "fault, message",
    [
        (faulty.CRASH, f"the FMU crashed with SIGSEGV in fmi2DoStep at t = {T_FAULT:g} s"),
        (
            faulty.HANG,
            f"no progress for {STALL_S} s in fmi2DoStep at t = {T_FAULT:g} s: the FMU hangs",
        ),
    ],
)
def test_a_crash_or_hang_of_the_fmu_fails_the_calibration_and_the_worker_goes_on(
    worker, trend, fault, message
):
    pid = worker.proc.pid
    c = calibrate(*trend, fault)
    assert c.status == "failed", (c.status, c.error, worker.log()[-3000:])
    assert c.error["message"] == message, c.error
    assert c.model_version is None and not c.result
    # The worker process survived, no pool process was lost, and it calibrates on.
    assert worker.proc.poll() is None and worker.proc.pid == pid
    assert "WorkerLostError" not in worker.log()


def test_the_worker_calibrates_the_same_fmu_without_its_fault(worker, trend):
    c = calibrate(*trend, 0)
    assert c.status == "done", (c.error, worker.log()[-3000:])
    assert c.result["parameters"]["K"]["value"] == pytest.approx(1.0, rel=0.05)
    assert c.figure and c.progress["percent"] == 100.0
