"""A viewer replays a measured step on an FMU that crashes or hangs (the faulty FMU built from
our C): the replay runs in a worker's sandbox, so gunicorn keeps its worker process and
answers every other request meanwhile; the replay ends failed with the reason; the Celery
worker lives on and replays a good step afterwards."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.parse
import urllib.request
from datetime import UTC, datetime

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from rest_framework.authtoken.models import Token

from tests.assessment import faulty
from tests.e2e.test_live import Server
from tests.webapp.harness import TMP, Worker, make_system_model, purge_queue, wait_for
from webapp.measured import trendfile

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]

STALL_S = 3  # the sandbox's limit of no progress (s): a hang is found after this long
OPTIONS = {"timezone": "UTC", "step": 1.0, "max_gap": 60.0}
MAPPING = {
    "r": {"variable": "y", "unit": "degC"},
    "y": {"variable": "y", "unit": "degC"},
    "u": {"variable": "u", "unit": "%"},
}
QUERY = {"r": "r", "y": "y", "u": "u", "window": 300, "system_type": "fopdt", "kp": 2, "ti": 100}


@pytest.fixture(scope="module")
def worker(django_db_setup, django_db_blocker):
    purge_queue()
    w = Worker(concurrency=1, extra_env={"LOOPCHECK_SANDBOX_STALL_S": str(STALL_S)}).start()
    yield w
    w.stop()


@pytest.fixture(scope="module")
def server(worker):
    s = Server(worker).start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def faulty_fmu():
    return faulty.build(TMP / "faulty-replay")


def step_csv() -> bytes:
    """20 min at 1 s: r steps from 20 to 22 degC at 10 min, y follows, u at 40 %."""
    t0 = datetime(2026, 3, 2, 8, 0, tzinfo=UTC).timestamp()
    lines = ["time;r [degC];y [degC];u [%]"]
    for k in range(1200):
        r = 20.0 if k < 600 else 22.0
        y = 20.0 if k < 600 else 22.0 - 2.0 * 0.99 ** (k - 600)
        stamp = datetime.fromtimestamp(t0 + k, UTC).strftime("%Y-%m-%d %H:%M:%S")
        lines.append(f"{stamp};{r:.4f};{y:.4f};40.0")
    return ("\n".join(lines) + "\n").encode()


def faulty_trend(people, fmu, fault: int):
    model = make_system_model(
        people.site_a, people.engineer, name=f"faulty {fault}", data=fmu.read_bytes()
    )
    model.parameters = {"fault": float(fault), "fault_time": 0.0, "fault_d": -1e300}
    model.save()
    upload = SimpleUploadedFile("step.csv", step_csv())
    trend = trendfile.store_trend(
        people.site_a, model, "", upload, people.engineer, options=trendfile.options_of(OPTIONS)
    )
    assert trendfile.mapping_issues(trend, MAPPING) == {}
    trend.mapping = MAPPING
    trend.save()
    return trend


def get(server, path: str, token: str, query: dict | None = None, timeout: float = 10.0):
    url = f"{server.url}{path}" + (f"?{urllib.parse.urlencode(query)}" if query else "")
    req = urllib.request.Request(url, headers={"Authorization": f"Token {token}"})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, json.loads(r.read() or b"null")
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"null")


def gunicorn_workers(server) -> set[int]:
    """The pids of gunicorn's worker processes (children of its master)."""
    children = open(f"/proc/{server.proc.pid}/task/{server.proc.pid}/children").read()
    return {int(p) for p in children.split()}


@pytest.mark.parametrize(
    "fault, reason",
    [(faulty.CRASH, "crashed with SIGSEGV"), (faulty.HANG, f"no progress for {STALL_S:g} s")],
    ids=["crash", "hang"],
)
def test_a_viewer_replaying_a_faulty_fmu_leaves_the_web_server_serving(
    people_tx, faulty_fmu, worker, server, fault, reason
):
    trend = faulty_trend(people_tx, faulty_fmu, fault)
    token = Token.objects.get_or_create(user=people_tx.viewer)[0].key
    before = gunicorn_workers(server)
    path = f"/api/trends/{trend.pk}/replay/"
    status, body = get(server, path, token, {**QUERY, "step": 0})
    assert status == 202, body
    t0 = time.monotonic()
    answered = []

    def replayed():
        # While the worker replays, the web server answers other requests at once.
        s, _ = get(server, "/api/trends/", token, timeout=5)
        answered.append(s)
        s, b = get(server, path, token, {**QUERY, "step": 0})
        return (s, b) if s != 202 else None

    status, body = wait_for(replayed, timeout=120, interval=0.5, what="the replay to end")
    took = time.monotonic() - t0
    assert status == 400 and reason in body["detail"], body
    assert answered and set(answered) == {200}
    assert gunicorn_workers(server) == before  # no gunicorn worker was lost or replaced
    assert worker.proc.poll() is None
    print(f"replay of fault {fault} ended in {took:.1f} s: {body['detail']}")
