"""Celery beat on the embedded defaults: ``manage.py serve`` with no Redis and no database
server starts beat beside its workers, beat sends the loops' check (every second here), and a
loop whose schedule is due is re-assessed through the worker, all driven over HTTP."""

from __future__ import annotations

from tests.e2e.serve import embedded_serve
from tests.e2e.test_embedded import call
from tests.webapp.harness import wait_for


def test_beat_of_serve_reassesses_a_due_loop():
    with embedded_serve("beat", concurrency=2, LOOPCHECK_LOOPS_CHECK_S="1") as served:
        base = served.base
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
