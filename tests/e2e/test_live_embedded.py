"""A live session on the embedded defaults (no Redis, no database server): ``manage.py serve``
with the Redis it starts itself (tasks and the live channel) and SQLite, driven by the reference
client over HTTP."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import urllib.request

from assessment import pipeline
from tests.e2e.test_embedded import call, free_port
from tests.webapp.harness import ROOT, TMP, fopdt_config, wait_for


def test_a_live_assessment_runs_on_the_embedded_defaults():
    var = TMP / "embedded-live-var"
    port = free_port()
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("REDIS_URL", "DATABASE_URL", "LOOPCHECK_QUEUE")
    }
    env.update(
        LOOPCHECK_VAR_DIR=str(var),
        LOOPCHECK_ADMIN_PASSWORD="live-pass-123",
        PYTHONWARNINGS="ignore",
    )
    log_path = TMP / "serve-live.log"
    proc = subprocess.Popen(
        [sys.executable, "manage.py", "serve", f"127.0.0.1:{port}", "--concurrency=2"],
        cwd=ROOT,
        env=env,
        stdout=open(log_path, "w"),  # noqa: SIM115 - the child writes to it
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    base = f"http://127.0.0.1:{port}"
    config = fopdt_config(1, name="Embedded live loop")
    config["controller"] = {"type": "external", "step_timeout": 30}
    config["simulation"]["time"] = 500  # 201 exchanges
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
            f"{base}/api/token/", data={"username": "engineer", "password": "live-pass-123"}
        )["token"]
        site = call(f"{base}/api/sites/", token=token)["results"][0]["id"]
        created = call(
            f"{base}/api/assessments/",
            token=token,
            data={"site": site, "config": config, "start": True},
        )
        client_args = ["--url", base, "--assessment", str(created["id"]), "--api-token", token]
        client = subprocess.run(
            [
                sys.executable,
                "-m",
                "assessment.loop.client",
                *client_args,
                "--kp",
                "1",
                "--ti",
                "100",
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert client.returncode == 0, client.stdout + client.stderr + log_path.read_text()[-3000:]
        assert "done, 201 steps answered" in client.stdout

        def done():
            a = call(f"{base}/api/assessments/{created['id']}/", token=token)
            return a if a["status"] in ("done", "failed") else None

        a = wait_for(done, timeout=120, interval=0.3, what="the assessment")
        assert a["status"] == "done", log_path.read_text()[-3000:]
        rows = call(f"{base}/api/assessments/{created['id']}/scenarios/", token=token)["results"]
        # The session went through the embedded Redis, as it does through a configured one.
        import redis
        from django.conf import settings

        from webapp import broker

        client = redis.Redis.from_url(broker.url(var))
        live_keys = client.scan_iter(f"{settings.REDIS_KEY_PREFIX}:live:*")
        (key,) = [k for k in live_keys if k.count(b":") == 2]
        assert client.hget(key, "state") == b"done"
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    builtin = dict(config, controller={"type": "pid", "kp": 1.0, "ti": 100.0})
    plan = pipeline.plan(builtin)
    expected = pipeline.run_tested(plan["config"], plan["scenarios"][0])["tested"]["kpis"]
    assert rows[0]["kpi_tested"]["itae"] == expected["itae"]
