"""A calibration can be cancelled (page and API, engineers only), and its task holds a lease
that the watchdog sweeps: a running one whose lease went silent is sent again, one lost too
often fails with the reason. A bad numeric field of a request is a 400 at its pointer."""

from __future__ import annotations

from datetime import timedelta

import pytest
import redis
from django.utils import timezone

from tests.webapp.harness import QUEUE, REDIS_URL, purge_queue
from tests.webapp.test_measured import (
    CAL_MAPPING,
    CAL_OPTIONS,
    api_for,
    calibration_request,
    client_for,
    files,  # noqa: F401 - the fixture
    mapped,
    reheater,  # noqa: F401 - the fixture
    upload,
)
from webapp.assessments import watchdog
from webapp.measured import calibrations, leases
from webapp.measured.models import Calibration, CalibrationStatus

pytestmark = [pytest.mark.django_db, pytest.mark.redis]


@pytest.fixture
def trend(people, reheater, files):  # noqa: F811
    return mapped(
        upload(people.site_a, reheater, people.engineer, files["calibration"], CAL_OPTIONS),
        CAL_MAPPING,
    )


def calibration(trend, files, status=CalibrationStatus.QUEUED, **fields) -> Calibration:  # noqa: F811
    return Calibration.objects.create(
        site=trend.site,
        trend=trend,
        name="c",
        request=calibration_request(files["problem"]),
        status=status,
        **fields,
    )


def test_the_api_cancels_a_queued_calibration_once(people, trend, files):  # noqa: F811
    c = calibration(trend, files)
    assert api_for(people.viewer).post(f"/api/calibrations/{c.pk}/cancel/").status_code == 403
    r = api_for(people.engineer).post(f"/api/calibrations/{c.pk}/cancel/")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    r = api_for(people.engineer).post(f"/api/calibrations/{c.pk}/cancel/")
    assert r.status_code == 409 and "cancelled" in r.json()["detail"]
    calibrations.run(c.pk)  # its task, delivered now, does nothing
    c.refresh_from_db()
    assert c.status == CalibrationStatus.CANCELLED and c.result is None


def test_the_page_cancels_a_running_calibration(people, trend, files):  # noqa: F811
    c = calibration(trend, files, status=CalibrationStatus.RUNNING)
    page = client_for(people.engineer).get(f"/measured/calibrations/{c.pk}/")
    assert 'id="cancel-calibration"' in page.content.decode()
    assert (
        'id="cancel-calibration"'
        not in client_for(people.viewer).get(f"/measured/calibrations/{c.pk}/").content.decode()
    )
    r = client_for(people.engineer).post(f"/measured/calibrations/{c.pk}/cancel/")
    assert r.status_code == 302
    c.refresh_from_db()
    assert c.status == CalibrationStatus.CANCELLED


def test_a_running_calibration_stops_at_its_next_progress_report(trend, files):  # noqa: F811
    c = calibration(trend, files, status=CalibrationStatus.RUNNING)

    class Setup:
        classes = []

    report = calibrations._Progress(c.pk, Setup())
    report({"phase": "fit", "evaluations": 1})  # still running: stored
    calibrations.cancel(c)
    report.last = 0.0
    with pytest.raises(calibrations.Cancelled):
        report({"phase": "fit", "evaluations": 2})


def queued() -> int:
    return redis.Redis.from_url(REDIS_URL).llen(QUEUE)


def test_a_silent_calibration_is_sent_again_and_fails_at_last(trend, files):  # noqa: F811
    purge_queue()
    c = calibration(trend, files, status=CalibrationStatus.RUNNING, beat_at=timezone.now())
    assert watchdog.sweep() == []  # alive
    for _ in range(leases.MAX_RESENDS):
        old = timezone.now() - timedelta(seconds=leases.LEASE_S + 1)
        Calibration.objects.filter(pk=c.pk).update(beat_at=old)
        assert watchdog.sweep() == [f"calibration {c.pk}: sent again"]
    assert queued() == leases.MAX_RESENDS
    Calibration.objects.filter(pk=c.pk).update(beat_at=old)
    assert watchdog.sweep() == [f"calibration {c.pk}: failed, its task lost"]
    c.refresh_from_db()
    assert c.status == CalibrationStatus.FAILED and "lost 4 times" in c.error["message"]


def test_the_lease_is_held_while_the_task_runs(trend, files):  # noqa: F811
    c = calibration(trend, files)

    class Task:
        name = leases.TASK

    leases._hold(task_id="t", task=Task(), args=(c.pk,))
    c.refresh_from_db()
    assert c.holder and c.beat_at is not None
    leases._release(task_id="t")
    c.refresh_from_db()
    assert c.holder == ""


BAD = [
    (lambda r: r["parameters"].update(V_flow_max="fast"), "/parameters/V_flow_max"),
    (lambda r: r["tuners"][1].update(bounds=[-1e308, 1e308]), "/tuners/1/bounds"),
    (lambda r: r["tuners"][1].update(bounds=[1e4, 1e307]), "/tuners/1/bounds/1"),
    (lambda r: r["tuners"].append(dict(r["tuners"][0])), "/tuners/4/name"),
    (lambda r: r.update(validation={"start": 1e7, "stop": 2e7}), "/validation/start"),
    (lambda r: r.update(warmup=1e12), "/warmup"),
    (lambda r: r.update(max_evaluations=10**9), "/max_evaluations"),
    (lambda r: r["tuners"][0].update(bounds=["a", 2]), "/tuners/0/bounds/0"),
]


@pytest.mark.parametrize("change, pointer", BAD, ids=[p for _, p in BAD])
def test_a_bad_request_is_a_400_at_its_pointer(people, trend, files, change, pointer):  # noqa: F811
    request = calibration_request(files["problem"])
    if pointer == "/parameters/V_flow_max":
        request["tuners"][0].pop("start", None)
    change(request)
    r = api_for(people.engineer).post(
        "/api/calibrations/", {"trend": trend.pk, "request": request}, format="json"
    )
    assert r.status_code == 400, r.content
    assert pointer in [i["pointer"] for i in r.json()["request"]], r.json()
    assert not Calibration.objects.exists()
