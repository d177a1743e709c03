"""The run command on its embedded defaults (no Redis, no database server): ``manage.py serve``
bootstraps, prints how to log in, and runs an assessment through a real worker process on
the Redis that the command starts itself, driven here over HTTP like a BMS would."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from tests.webapp.harness import ROOT, TMP, fopdt_config, wait_for


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def call(url: str, *, token: str | None = None, data: dict | None = None) -> dict:
    headers = {"Content-Type": "application/json"}
    if token:
        headers["Authorization"] = f"Token {token}"
    body = json.dumps(data).encode() if data is not None else None
    request = urllib.request.Request(
        url, data=body, headers=headers, method="POST" if data is not None else "GET"
    )
    with urllib.request.urlopen(request, timeout=10) as response:
        return json.loads(response.read())


def test_serve_runs_the_whole_product_without_servers():
    var = TMP / "embedded-var"
    port = free_port()
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("REDIS_URL", "DATABASE_URL", "LOOPCHECK_QUEUE")
    }
    env.update(
        LOOPCHECK_VAR_DIR=str(var),
        LOOPCHECK_ADMIN_PASSWORD="first-pass-123",
        PYTHONWARNINGS="ignore",
    )
    log = open(TMP / "serve.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "manage.py", "serve", f"127.0.0.1:{port}", "--concurrency=1"],
        cwd=ROOT,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    base = f"http://127.0.0.1:{port}"
    try:

        def up():
            try:
                urllib.request.urlopen(f"{base}/login/", timeout=2)
                return True
            except OSError:
                assert proc.poll() is None, (TMP / "serve.log").read_text()
                return False

        wait_for(up, timeout=60, interval=0.3, what="the server")
        printed = (TMP / "serve.log").read_text()
        assert "Log in as engineer / first-pass-123" in printed
        token = call(
            f"{base}/api/token/", data={"username": "engineer", "password": "first-pass-123"}
        )["token"]
        site = call(f"{base}/api/sites/", token=token)["results"][0]["id"]
        created = call(
            f"{base}/api/assessments/",
            token=token,
            data={"site": site, "config": fopdt_config(4), "start": True},
        )

        def done():
            a = call(f"{base}/api/assessments/{created['id']}/", token=token)
            return a if a["status"] in ("done", "failed") else None

        a = wait_for(done, timeout=120, interval=0.3, what="the assessment")
        assert a["status"] == "done", (TMP / "serve.log").read_text()[-3000:]
        assert a["progress"]["n_done"] == 4 and a["summary"]["n_ok"] == 4
        # The embedded broker is a real Redis on a unix socket, and no message is left in it.
        import redis

        from webapp import broker

        client = redis.Redis.from_url(broker.url(var))
        # Nothing is left behind; the summary's helper tasks that found no chunk to take may
        # still be on their way through the queue when the run is done.
        wait_for(
            lambda: client.llen("loopcheck") == 0 and client.hlen("unacked") == 0,
            timeout=60,
            interval=0.2,
            what="the queue to drain",
        )
    finally:
        proc.send_signal(signal.SIGTERM)  # serve stops its worker itself
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)

    # Nothing of the group is left running (its last processes may take a moment to exit).
    def gone() -> bool:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            return True
        return False

    deadline = time.monotonic() + 10
    while not gone() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert gone(), "serve left a process running: " + _group(proc.pid)
    assert not broker.socket_path(var).exists() or not broker._answers(broker.socket_path(var))


def _group(pgid: int) -> str:
    """The processes of process group ``pgid`` (pid, state, command), for a failure message."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid:
                cmd = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
                out.append(f"{stat.parent.name} {fields[0]} {cmd[:80]}")
        except (OSError, ValueError, IndexError):
            continue
    return "; ".join(out) or "none listed"
