"""``manage.py serve`` supervises what it started: SIGKILL its embedded Redis, its task worker
and its live-session worker, one after the other; each is started again, the log says so, the
API answers (no 500 from a missing broker) and a run started afterwards ends done."""

from __future__ import annotations

import os
import re
import signal
import time
import urllib.error
import urllib.request

from tests.e2e.serve import embedded_serve
from tests.e2e.test_embedded import call
from tests.webapp.harness import TMP, fopdt_config, wait_for

LOG = TMP / "serve-supervised.log"  # as embedded_serve("supervised") writes it


def started(name: str) -> list[int]:
    """The pids the log gives to ``name`` as it starts it ("started <name> (pid N)", then
    "<name> started again (pid N)"), in order."""
    text = LOG.read_text(errors="replace")
    first = re.findall(rf"serve: started {name} \(pid (\d+)\)", text)
    again = re.findall(rf"serve: {name} started again \(pid (\d+)\)", text)
    return [int(p) for p in first + again]


def token_status(base: str) -> int:
    req = urllib.request.Request(
        f"{base}/api/token/",
        data=b'{"username": "engineer", "password": "first-pass-123"}',
        headers={"Content-Type": "application/json"},
        method="POST",
    )
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


def test_serve_starts_again_each_child_that_dies():
    names = ("the embedded Redis", "the task worker", "the live-session worker")
    with embedded_serve(
        "supervised", concurrency=1, up_timeout=90, LOOPCHECK_LIVE_CONCURRENCY="1"
    ) as served:
        base = served.base
        for name in names:
            (pid,) = started(name)
            os.kill(pid, signal.SIGKILL)
            t0 = time.monotonic()
            again = wait_for(
                lambda name=name: started(name)[1:] or None,
                timeout=30,
                interval=0.2,
                what=f"{name} started again",
            )
            print(f"{name}: started again {time.monotonic() - t0:.1f} s after its SIGKILL")
            assert again[0] != pid
            assert re.search(rf"serve: {name} \(pid {pid}\) ended with status -9", LOG.read_text())
        assert wait_for(lambda: token_status(base) == 200, timeout=30, what="the token endpoint")
        token = call(
            f"{base}/api/token/", data={"username": "engineer", "password": "first-pass-123"}
        )["token"]
        site = call(f"{base}/api/sites/", token=token)["results"][0]["id"]
        created = call(
            f"{base}/api/assessments/",
            token=token,
            data={"site": site, "config": fopdt_config(2, evaluations=40), "start": True},
        )

        def done():
            a = call(f"{base}/api/assessments/{created['id']}/", token=token)
            return a if a["status"] in ("done", "failed") else None

        a = wait_for(done, timeout=120, interval=0.3, what="the assessment")
        assert a["status"] == "done", LOG.read_text()[-3000:]
