"""``manage.py serve`` on its embedded defaults, for the tests that drive the whole product
over HTTP: no REDIS_URL, no DATABASE_URL, a var/ folder of the test's own."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from tests.e2e.test_embedded import free_port
from tests.webapp.harness import ROOT, TMP, wait_for

#: The first user's password that the served product is started with.
PASSWORD = "first-pass-123"


@dataclass
class Served:
    base: str
    proc: subprocess.Popen
    log: Path


@contextlib.contextmanager
def embedded_serve(
    name: str, *, concurrency: int, up_timeout: float = 60.0, **env
) -> Iterator[Served]:
    """Start ``manage.py serve`` with var/ and its log under the test folder (``name``), the
    extra environment ``env``; wait until it answers; stop its whole process group after."""
    clean = {
        k: v
        for k, v in os.environ.items()
        if k not in ("REDIS_URL", "DATABASE_URL", "LOOPCHECK_QUEUE")
    }
    clean.update(
        LOOPCHECK_VAR_DIR=str(TMP / f"{name}-var"),
        LOOPCHECK_ADMIN_PASSWORD=PASSWORD,
        PYTHONWARNINGS="ignore",
        **env,
    )
    log_path = TMP / f"serve-{name}.log"
    port = free_port()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            [
                sys.executable,
                "manage.py",
                "serve",
                f"127.0.0.1:{port}",
                f"--concurrency={concurrency}",
            ],
            cwd=ROOT,
            env=clean,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        served = Served(f"http://127.0.0.1:{port}", proc, log_path)
        try:

            def up():
                try:
                    urllib.request.urlopen(f"{served.base}/login/", timeout=2)
                    return True
                except OSError:
                    assert proc.poll() is None, log_path.read_text()
                    return False

            wait_for(up, timeout=up_timeout, interval=0.3, what="the server")
            yield served
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=90)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
