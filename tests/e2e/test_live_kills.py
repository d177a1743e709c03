"""Any single kill of a run with an external controller, survived: the live-session worker is
killed (SIGKILL of its process group) while its session waits for the controller, or the task
worker while it optimises the run's references; started again, the run ends without anyone's
action, and the controller is told how its session ended. Each test prints the time from the
restart to the run's end.

Production's topology: a worker on the task queue and one on the live-session queue, gunicorn
and the controller over HTTP, a redis-server of the module's own. Redis's own redelivery is out
of the way (a visibility timeout of an hour; on the shared server any other test's worker would
hand the killed worker's tasks out again after its own 30 s): the watchdog's leases bring each
run back, with the lease and sweep of tests/e2e/test_kills.py (LOOPCHECK_TEST_LEASE_S,
LOOPCHECK_TEST_SWEEP_S).
"""

from __future__ import annotations

import time

import pytest
from rest_framework.authtoken.models import Token

from tests.e2e.redis_server import sent_to_own_redis
from tests.e2e.test_kills import LEASE_S, RECOVERY_S, SWEEP_S, WATCHDOG
from tests.e2e.test_live import KP, TI, Api, Server, live_config, run_client, sessions, start
from tests.webapp.harness import QUEUE, TMP, Worker, wait_ended, wait_for
from webapp.assessments.models import Assessment, ScenarioResult, Status, TaskLease
from webapp.live.models import LiveSession, LiveState, ScenarioPart

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]


@pytest.fixture(scope="module")
def workers(django_db_setup, django_db_blocker):
    """A task worker and a live-session worker of one process each, and gunicorn, on a Redis
    of their own."""
    with sent_to_own_redis(TMP / "live-kills-redis") as redis_server:
        env = {"REDIS_URL": redis_server.url, **WATCHDOG}
        yield from _started(env)


def _started(env: dict):
    tasks = Worker(concurrency=1, queues=(QUEUE,), visibility_timeout=3600.0, extra_env=env)
    live = Worker(
        concurrency=1, queues=(f"{QUEUE}-live",), visibility_timeout=3600.0, extra_env=env
    )
    server = None
    try:
        tasks.start()
        live.start()
        server = Server(live).start()
        yield tasks, live, server
    finally:
        if server is not None:
            server.stop()
        live.stop()
        tasks.stop()


def killed_until_ended(
    worker: Worker, a: Assessment, what: str, meanwhile=None, logs: tuple[Worker, ...] = ()
) -> Assessment:
    """Kill the worker, call ``meanwhile``, start the worker again; the run once it ended, with
    the seconds from the kill and from the restart printed (the other worker's watchdog may
    end it before the restart is through). A run that does not end fails the test with what
    the database holds of it and the ends of the logs of the worker and of ``logs``."""
    worker.kill()
    killed = time.monotonic()
    if meanwhile is not None:
        meanwhile()
    worker.start()
    ready = time.monotonic()
    try:
        a = wait_ended(a, timeout=RECOVERY_S)
    except pytest.fail.Exception as exc:
        pytest.fail(f"{exc}\n{where_it_stands(a, (worker, *logs))}")
    end = time.monotonic()
    print(
        f"killed during {what}: {a.status} {end - killed:.1f} s after the kill, "
        f"{max(0.0, end - ready):.1f} s after the restarted worker was ready "
        f"(lease {LEASE_S:g} s, sweep {SWEEP_S:g} s)"
    )
    return a


def where_it_stands(a: Assessment, workers: tuple[Worker, ...]) -> str:
    """The run's state, its sessions, stored halves and leases, and each worker's log end."""
    a.refresh_from_db()
    lines = [f"assessment {a.pk}: {a.status} {a.error or ''}"]
    lines += [
        f"session {s.pk} (scenario {s.index}): {s.state} step {s.step} {s.error or ''}"
        for s in LiveSession.objects.filter(assessment=a).order_by("index")
    ]
    parts = ScenarioPart.objects.filter(assessment=a).order_by("index", "kind")
    lines.append("parts: " + ", ".join(f"{p.index} {p.kind}" for p in parts))
    results = ScenarioResult.objects.filter(assessment=a).order_by("index")
    lines.append("results: " + ", ".join(f"{r.index} {r.status}" for r in results))
    lines += [
        f"lease batch {x.batch}: done {x.done} resent {x.resent} holder {x.holder!r} "
        f"beat {x.beat_at:%H:%M:%S}"
        for x in TaskLease.objects.filter(assessment=a).order_by("batch")
    ]
    for w in workers:
        lines += [
            f"---- the end of the log of the worker on {', '.join(w.queues)}",
            w.log()[-6000:],
        ]
    return "\n".join(lines)


def references(a: Assessment) -> int:
    return ScenarioPart.objects.filter(assessment=a, kind="reference").count()


def test_killed_during_a_live_session(workers, people_tx):
    tasks, live, server = workers
    a = start(people_tx, live_config(1, step_timeout=300))
    (session,) = sessions(a, 1)
    api = Api(server.url, session)
    obs = wait_for(
        lambda: (lambda r: r[1] if r[0] == 200 else None)(api.call("GET", "observation/")),
        timeout=60,
        what="the first observation",
    )
    for k in range(50):  # the controller answers 50 steps, then the worker dies
        code, obs = api.step(k, 10.0)
        assert code == 200 and obs["step"] == k + 1, obs
    wait_for(lambda: references(a) == 1, timeout=60, what="the reference")
    assert LiveSession.objects.get(pk=session.pk).state == LiveState.RUNNING

    a = killed_until_ended(live, a, "a live session", logs=(tasks,))
    assert a.status == Status.DONE, (a.error, live.log()[-3000:])
    session.refresh_from_db()
    assert session.state == LiveState.FAILED and session.error["code"] == "live_worker_lost"
    (row,) = ScenarioResult.objects.filter(assessment=a)
    assert row.status == "failed" and row.error["code"] == "live_worker_lost"
    # The controller is told: its next call is refused with how the session ended.
    code, body = Api(server.url, session).step(50, 10.0)
    assert (code, body["code"]) == (409, "session_failed"), body
    assert body["error"]["code"] == "live_worker_lost"
    assert session.step == 50  # the exchanges before the kill are kept


def test_killed_during_a_live_runs_references(workers, people_tx):
    tasks, live, server = workers
    logged = len(tasks.log())
    a = start(people_tx, live_config(2, step_timeout=300))
    sessions(a, 2)
    # The task worker took the references' tasks and optimises the first: kill it there.
    wait_for(
        lambda: "run_references" in tasks.log()[logged:],
        timeout=60,
        interval=0.05,
        what="the references under way",
    )

    def controller():
        assert references(a) < 2, "the references ended before the kill"
        token, _ = Token.objects.get_or_create(user=people_tx.engineer)
        done = run_client(
            server.url,
            *("--assessment", str(a.pk), "--api-token", token.key),
            *("--kp", str(KP), "--ti", str(TI)),
        )
        assert done.returncode == 0, done.stdout + done.stderr

    a = killed_until_ended(tasks, a, "a live run's references", meanwhile=controller, logs=(live,))
    assert a.status == Status.DONE, (a.error, tasks.log()[-3000:])
    rows = list(ScenarioResult.objects.filter(assessment=a).order_by("index"))
    assert [r.status for r in rows] == ["ok", "ok"], [r.error for r in rows]
    assert all(r.eta is not None for r in rows) and a.summary["n_ok"] == 2
