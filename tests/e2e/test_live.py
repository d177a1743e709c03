"""Live sessions end to end: a real worker process, the real Redis, a running HTTP server on
loopback, and the reference client as a separate process talking HTTP to it.

The client's PID is the engine's own PidController, and JSON carries floats exactly (repr), so
the KPIs of a live assessment equal those of the same PID run built in.
"""

from __future__ import annotations

import http.client
import json
import os
import signal
import socket
import subprocess
import sys
import urllib.parse
import urllib.request

import pytest
from rest_framework.authtoken.models import Token

from assessment import pipeline
from tests.webapp.harness import ROOT, TMP, Worker, fopdt_config, purge_queue, wait_for
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status
from webapp.live.models import LiveSession, ScenarioPart

pytestmark = [pytest.mark.redis, pytest.mark.django_db(transaction=True)]

KP, TI = 1.0, 100.0


@pytest.fixture(scope="module")
def worker(django_db_setup, django_db_blocker):
    purge_queue()
    w = Worker(concurrency=3).start()
    yield w
    w.stop()


class Server:
    """gunicorn (threads, keep-alive) serving the web app on loopback, on the test database."""

    def __init__(self, worker: Worker):
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            self.port = sock.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = worker.env()
        self.log_path = TMP / f"gunicorn-{self.port}.log"
        self.proc: subprocess.Popen | None = None

    def start(self) -> Server:
        cmd = [sys.executable, "-m", "gunicorn", "webapp.wsgi:application"]
        cmd += ["-b", f"127.0.0.1:{self.port}", "-k", "gthread", "--threads", "4", "-w", "1"]
        self.proc = subprocess.Popen(
            cmd,
            cwd=ROOT,
            env=self.env,
            stdout=open(self.log_path, "w"),  # noqa: SIM115 - the child writes to it
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

        def up():
            assert self.proc.poll() is None, self.log_path.read_text()
            try:
                urllib.request.urlopen(f"{self.url}/login/", timeout=2)
                return True
            except OSError:
                return False

        wait_for(up, timeout=30, interval=0.2, what="the web server")
        return self

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)


@pytest.fixture(scope="module")
def server(worker):
    s = Server(worker).start()
    yield s
    s.stop()


def live_config(n: int, **controller) -> dict:
    config = fopdt_config(n, name="Live FOPDT loop")
    config["controller"] = {"type": "external", **controller}
    return config


def start(people, config: dict) -> Assessment:
    a = Assessment.objects.create(site=people.site_a, name=config["name"], config=config)
    workflow.start(a)
    return a


def run_client(url: str, *args: str, timeout: float = 90.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "assessment.loop.client", "--url", url, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def wait_done(pk: int, timeout: float = 90.0) -> Assessment:
    def finished():
        a = Assessment.objects.get(pk=pk)
        return a if a.status in (Status.DONE, Status.FAILED, Status.CANCELLED) else None

    return wait_for(finished, timeout=timeout, interval=0.2, what=f"assessment {pk} to finish")


def sessions(a: Assessment, n: int) -> list[LiveSession]:
    return wait_for(
        lambda: (lambda s: s if len(s) == n else None)(
            list(LiveSession.objects.filter(assessment=a).order_by("index"))
        ),
        timeout=30,
        what="the live sessions",
    )


def builtin_kpis(config: dict) -> list[dict]:
    """The tested KPIs of the same assessment with the PID built in."""
    builtin = dict(config, controller={"type": "pid", "kp": KP, "ti": TI})
    plan = pipeline.plan(builtin)
    return [pipeline.run_tested(plan["config"], s)["tested"]["kpis"] for s in plan["scenarios"]]


def assert_same_kpis(rows, expected) -> None:
    for row, exp in zip(rows, expected, strict=True):
        assert row.status == "ok", row.error
        for name, value in exp.items():
            if value is None:
                assert row.kpi_tested[name] is None, name
            else:
                assert row.kpi_tested[name] == pytest.approx(value, rel=1e-9, abs=1e-12), name


class Api:
    """Calls of a live-controller gateway: one keep-alive connection, the session token."""

    def __init__(self, url: str, session: LiveSession, token: str | None = None):
        parts = urllib.parse.urlsplit(url)
        self.conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=30)
        self.base = f"/api/live/{session.pk}/"
        self.token = session.token if token is None else token

    def call(self, method: str, path: str = "", body: bytes | None = None) -> tuple[int, dict]:
        headers = {"Content-Type": "application/json"}
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        self.conn.request(method, self.base + path, body=body, headers=headers)
        response = self.conn.getresponse()
        return response.status, json.loads(response.read() or b"{}")

    def step(self, step, u) -> tuple[int, dict]:
        return self.call("POST", "step/", json.dumps({"step": step, "u": u}).encode())


def test_reference_client_over_http_equals_the_builtin_pid(server, people_tx, worker):
    config = live_config(2)
    a = start(people_tx, config)
    token, _ = Token.objects.get_or_create(user=people_tx.engineer)
    done = run_client(
        server.url,
        *("--assessment", str(a.pk), "--api-token", token.key),
        *("--kp", str(KP), "--ti", str(TI)),
    )
    assert done.returncode == 0, done.stdout + done.stderr + worker.log()[-3000:]
    assert done.stdout.count(": done, 601 steps answered") == 2, done.stdout

    a = wait_done(a.pk)
    assert a.status == Status.DONE, (a.error, worker.log()[-3000:])
    rows = list(ScenarioResult.objects.filter(assessment=a).order_by("index"))
    assert_same_kpis(rows, builtin_kpis(config))
    # The references ran beside the sessions; eta and the summary follow as for any run.
    assert all(r.eta is not None and r.reference.get("kp") for r in rows)
    assert a.summary["n_ok"] == 2 and a.summary["suggestion"] is not None
    assert all(s.state == "done" and s.step == 601 for s in sessions(a, 2))


def test_bad_late_and_out_of_order_calls_are_refused_and_change_nothing(server, people_tx, worker):
    a = start(people_tx, live_config(1, step_timeout=30))
    (session,) = sessions(a, 1)
    api = Api(server.url, session)

    assert Api(server.url, session, token="wrong").call("GET")[0] == 401
    assert Api(server.url, session, token="").call("GET", "observation/")[0] == 401

    def first_observation():
        code, body = api.call("GET", "observation/")
        return body if code == 200 else None

    obs = wait_for(first_observation, timeout=30, what="the first observation")
    assert obs["step"] == 0 and obs["state"] == "waiting" and obs["n_steps"] == 601

    refused = [
        (api.step(1, 10.0), 409, "step_ahead"),
        (api.call("POST", "step/", b"{not json"), 400, "bad_json"),
        (api.call("POST", "step/", b'{"step": 0}'), 400, "bad_u"),
        (api.call("POST", "step/", b'{"step": "0", "u": 1}'), 400, "bad_step"),
        (api.call("POST", "step/", b'{"step": 0, "u": 1, "x": 2}'), 400, "bad_body"),
        (api.call("POST", "step/", b'{"step": 0, "u": NaN}'), 422, "u_not_finite"),
        (api.call("POST", "step/", b'{"step": 0, "u": Infinity}'), 422, "u_not_finite"),
        (api.step(0, 1e9), 422, "u_out_of_range"),
        (api.step(0, -0.5), 422, "u_out_of_range"),
    ]
    for (code, body), want_code, want in refused:
        assert (code, body["code"]) == (want_code, want), body
        assert body["detail"]
    # Nothing of it reached the loop: the same observation still awaits u.
    assert api.call("GET", "observation/")[1] == obs

    code, nxt = api.step(0, 10.0)
    assert code == 200 and nxt["step"] == 1 and nxt["u_prev"] == 10.0 and nxt["t"] == obs["t"] + 1
    code, body = api.step(0, 55.0)  # repeated
    assert (code, body["code"], body["expected_step"]) == (409, "step_answered", 1)
    code, nxt2 = api.step(1, 20.0)
    assert code == 200 and nxt2["step"] == 2 and nxt2["u_prev"] == 20.0

    assert api.call("POST", "stop/")[0] == 202
    wait_for(
        lambda: LiveSession.objects.filter(pk=session.pk, state="failed").first(),
        timeout=30,
        what="the stopped session",
    )
    code, body = api.step(2, 30.0)  # late: the session has ended
    assert (code, body["code"]) == (409, "session_failed")
    code, status = api.call("GET")
    assert status["state"] == "failed" and status["error"]["code"] == "live_stopped"
    # The trajectory holds exactly the two accepted outputs.
    rows = api.call("GET", "trajectory/")[1]["rows"]
    assert [r[4] for r in rows] == [10.0, 20.0]
    a = wait_done(a.pk)
    (row,) = ScenarioResult.objects.filter(assessment=a)
    assert row.status == "failed" and row.error["code"] == "live_stopped"


def test_a_client_that_goes_silent_times_out_and_the_session_resumes(server, people_tx, worker):
    config = live_config(1, step_timeout=1.0)
    a = start(people_tx, config)
    (session,) = sessions(a, 1)
    args = ("--session", str(session.pk), "--token", session.token, "--kp", str(KP))
    args += ("--ti", str(TI))

    gone = run_client(server.url, *args, "--max-steps", "150")
    assert gone.returncode == 3, gone.stdout + gone.stderr
    a = wait_done(a.pk)
    session.refresh_from_db()
    assert session.state == "timed_out" and session.step == 150
    assert session.error["code"] == "live_timeout" and "step 150" in session.error["message"]
    # Nothing else is lost: the reference is kept and the scenario shows the reason.
    assert ScenarioPart.objects.filter(assessment=a, kind="reference").count() == 1
    (row,) = ScenarioResult.objects.filter(assessment=a)
    assert row.status == "failed" and row.error["code"] == "live_timeout"

    token, _ = Token.objects.get_or_create(user=people_tx.engineer)
    from rest_framework.test import APIClient

    api = APIClient()
    api.credentials(HTTP_AUTHORIZATION=f"Token {token.key}")
    resumed = api.post(f"/api/live-sessions/{session.pk}/resume/")
    assert resumed.status_code == 202, resumed.json()
    again = run_client(server.url, *args)
    assert again.returncode == 0, again.stdout + again.stderr + worker.log()[-3000:]
    assert "resumed at step 150: replayed 150 steps" in again.stdout
    assert "451 steps answered" in again.stdout

    a = wait_done(a.pk)
    assert a.status == Status.DONE, a.error
    session.refresh_from_db()
    assert (session.state, session.attempt, session.step) == ("done", 2, 601)
    # The interrupted and resumed run is the uninterrupted one.
    assert_same_kpis(list(ScenarioResult.objects.filter(assessment=a)), builtin_kpis(config))


def test_a_session_no_controller_takes_up_times_out(people_tx, worker):
    a = start(people_tx, live_config(1, connect_timeout=0.5))
    a = wait_done(a.pk)
    (session,) = LiveSession.objects.filter(assessment=a)
    assert session.state == "timed_out" and session.step == 0
    assert session.error["code"] == "live_no_controller"
    assert a.status == Status.DONE and a.summary["n_failed"] == 1
