"""Celery beat on the embedded defaults: ``manage.py serve`` with no Redis and no database
server starts beat beside its workers, beat sends the loops' check (every second here), and a
loop whose schedule is due is re-assessed through the worker, all driven over HTTP."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import urllib.request

from tests.e2e.test_embedded import call, free_port
from tests.webapp.harness import ROOT, TMP, wait_for


def test_beat_of_serve_reassesses_a_due_loop():
    var = TMP / "embedded-beat-var"
    port = free_port()
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("REDIS_URL", "DATABASE_URL", "LOOPCHECK_QUEUE")
    }
    env.update(
        LOOPCHECK_VAR_DIR=str(var),
        LOOPCHECK_ADMIN_PASSWORD="first-pass-123",
        LOOPCHECK_LOOPS_CHECK_S="1",
        PYTHONWARNINGS="ignore",
    )
    log_path = TMP / "serve-beat.log"
    log = open(log_path, "w")  # noqa: SIM115 - the child writes to it for its whole life
    proc = subprocess.Popen(
        [sys.executable, "manage.py", "serve", f"127.0.0.1:{port}", "--concurrency=2"],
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
                assert proc.poll() is None, log_path.read_text()
                return False

        wait_for(up, timeout=60, interval=0.3, what="the server")
        token = call(
            f"{base}/api/token/", data={"username": "engineer", "password": "first-pass-123"}
        )["token"]
        site = call(f"{base}/api/sites/", token=token)["results"][0]["id"]
        loop = call(
            f"{base}/api/loops/",
            token=token,
            data={
                "site": site,
                "name": "FOPDT loop",
                "system": "fopdt",
                "kp": 2.0,
                "ti": 120,
                "y_point": "L.y",
                "r_point": "L.r",
                "every_days": 7,
            },
        )
        # no run yet and a bundled type: due at beat's next check
        runs = wait_for(
            lambda: call(f"{base}/api/loops/{loop['id']}/", token=token)["assessments"],
            timeout=60,
            what="beat's check to start the loop's run",
        )
        assert runs[0]["trigger"] == "schedule"
        done = wait_for(
            lambda: (
                call(f"{base}/api/assessments/{runs[0]['assessment']}/", token=token)["status"]
                in ("done", "failed")
                and call(f"{base}/api/assessments/{runs[0]['assessment']}/", token=token)
            ),
            timeout=600,
            interval=1.0,
            what="the scheduled run to end",
        )
        assert done["status"] == "done", done.get("error")
        assert done["config"]["controller"]["kp"] == 2.0
        # beat keeps checking: the loop is not due again within its 7 days
        after = call(f"{base}/api/loops/{loop['id']}/", token=token)["assessments"]
        assert len(after) == 1
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=90)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        log.close()
