"""Live sessions: the HTTP round trip per step on loopback, one session and five at once.

    .venv/bin/python bench/bench_live.py [--steps 2000] [--sessions 5] [--store redis|files]
        [--server gunicorn|runserver] [--web-workers 3] [--threads 4]

Starts what a deployment runs: gunicorn (gthread workers, keep-alive) serving the web app, a
Celery worker whose tasks run the master loops, Redis (REDIS_URL, default db 14) as broker and
channel store, SQLite in a temporary folder. Each controller is a separate process running the
reference client's protocol (assessment.loop.client.Http, one keep-alive connection, the built-in
PID) and timing every POST .../step/ round trip: the observation goes out, u comes back, the
FMU steps, the next observation is the answer.

Prints the median and 99th percentile of the round trip, the steps per second of one session,
and of five sessions together (the target: at least 500/s for one, and five together keep at
least 80 % of that).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
TMP = Path(tempfile.mkdtemp(prefix="loopcheck-bench-live-"))
QUEUE = f"loopcheck-bench-live-{os.getpid()}"


def environment(store: str) -> dict:
    env = dict(os.environ)
    env.update(
        LOOPCHECK_VAR_DIR=str(TMP / "var"),
        DATABASE_URL=f"sqlite:///{TMP / 'bench.sqlite3'}",
        DJANGO_SETTINGS_MODULE="webapp.settings",
        REDIS_URL=os.environ.get("REDIS_URL", "redis://127.0.0.1:6379/14"),
        LOOPCHECK_QUEUE=QUEUE,
        LOOPCHECK_LIVE_STORE=store,
        PYTHONWARNINGS="ignore",
    )
    return env


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait(predicate, timeout: float, what: str):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise SystemExit(f"timed out waiting for {what}")


def start(cmd: list[str], env: dict, log: str) -> subprocess.Popen:
    return subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=env,
        stdout=open(TMP / log, "w"),  # noqa: SIM115 - the child writes to it
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def config(n: int, steps: int) -> dict:
    from tests.webapp.harness import fopdt_config

    c = fopdt_config(n, name="Bench live", evaluations=10)
    c["controller"] = {"type": "external", "step_timeout": 30}
    c["simulation"]["time"] = 300 + steps - 1  # the window's samples are the exchanges
    return c


def drive(args: tuple[str, int, str]) -> tuple[list[float], float, float]:
    """One controller process: (round trips in s, wall time of its first and last step)."""
    from assessment.loop.client import Http, PidOptions

    url, sid, token = args
    http_ = Http(url, headers={"Authorization": f"Bearer {token}"})
    base = f"/api/live/{sid}/"
    while True:
        code, status = http_.call("GET", base)
        if status.get("state") not in (None, "queued"):
            break
        time.sleep(0.05)
    info = status["info"]
    pid = PidOptions(kp=1.0, ti=100.0).build(info)
    pid.reset(r0=info["start"]["r"], y0=info["start"]["y"], u0=info["start"]["u"])
    while True:
        code, obs = http_.call("GET", base + "observation/")
        if code == 200:
            break
        time.sleep(0.05)
    times = []
    first = time.perf_counter()
    while obs["state"] in ("waiting", "running"):
        u = pid.output(obs)
        t0 = time.perf_counter()
        code, obs = http_.call("POST", base + "step/", {"step": obs["step"], "u": u})
        times.append(time.perf_counter() - t0)
        if code != 200:
            raise SystemExit(f"step refused: {code} {obs}")
    last = time.perf_counter()
    http_.close()
    if obs["state"] != "done":
        raise SystemExit(f"session {sid} ended {obs['state']}: {obs.get('error')}")
    return times, first, last


def run_assessment(url: str, api_token: str, site: int, n: int, steps: int) -> list:
    from assessment.loop.client import Http, wait_sessions

    api = Http(url, headers={"Authorization": f"Token {api_token}"})
    code, a = api.call("POST", "/api/assessments/", {"site": site, "config": config(n, steps)})
    assert code == 201, a
    code, _ = api.call("POST", f"/api/assessments/{a['id']}/start/")
    assert code == 202
    sessions = wait_sessions(url, a["id"], api_token)
    wait(lambda: len(wait_sessions(url, a["id"], api_token)) == n, 30, "the sessions")
    sessions = wait_sessions(url, a["id"], api_token)
    with multiprocessing.get_context("spawn").Pool(n) as pool:
        out = pool.map(drive, [(url, s["id"], s["token"]) for s in sessions])
    wait(
        lambda: api.call("GET", f"/api/assessments/{a['id']}/")[1]["status"] == "done",
        120,
        "the assessment",
    )
    api.close()
    return out


def row(name: str, results: list) -> tuple[str, str, str, str, float]:
    times = sorted(t for r in results for t in r[0])
    n = len(times)
    wall = max(r[2] for r in results) - min(r[1] for r in results)
    rate = n / wall
    p99 = times[min(n - 1, int(0.99 * n))]
    return name, f"{statistics.median(times) * 1e3:.2f}", f"{p99 * 1e3:.2f}", f"{n}", rate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=2000, help="exchanges per session")
    p.add_argument("--sessions", type=int, default=5)
    p.add_argument("--store", choices=["redis", "files"], default="redis")
    p.add_argument("--server", choices=["gunicorn", "runserver"], default="gunicorn")
    p.add_argument("--web-workers", type=int, default=3)
    p.add_argument("--threads", type=int, default=4)
    args = p.parse_args()

    env = environment(args.store)
    os.environ.update(env)
    subprocess.run([sys.executable, "manage.py", "migrate", "-v0"], cwd=ROOT, env=env, check=True)
    import django

    django.setup()
    from django.contrib.auth import get_user_model
    from rest_framework.authtoken.models import Token

    from webapp.sites.models import Membership, Role, Site

    user = get_user_model().objects.create_user("bench", password="bench-pw-1")
    site = Site.objects.create(name="Bench site")
    Membership.objects.create(user=user, site=site, role=Role.ENGINEER)
    api_token = Token.objects.create(user=user).key

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    if args.server == "gunicorn":
        web_cmd = [sys.executable, "-m", "gunicorn", "webapp.wsgi:application"]
        web_cmd += ["-b", f"127.0.0.1:{port}", "-k", "gthread", "--threads", str(args.threads)]
        web_cmd += ["-w", str(args.web_workers)]
    else:
        web_cmd = [sys.executable, "manage.py", "runserver", f"127.0.0.1:{port}", "--noreload"]
    worker_cmd = [sys.executable, "-m", "celery", "-A", "webapp", "worker", "-Q", QUEUE]
    worker_cmd += ["--pool=prefork", f"--concurrency={args.sessions + 1}", "--loglevel=WARNING"]
    worker_cmd += ["--without-gossip", "--without-mingle", "--without-heartbeat"]
    web = start(web_cmd, env, "web.log")
    worker = start(worker_cmd, env, "worker.log")
    try:
        import urllib.request

        def up():
            try:
                urllib.request.urlopen(f"{url}/login/", timeout=2)
                return True
            except OSError:
                return False

        wait(up, 60, "the web server")
        time.sleep(2.0)  # the worker's pool
        rows = [row("1 session", run_assessment(url, api_token, site.pk, 1, args.steps))]
        many = run_assessment(url, api_token, site.pk, args.sessions, args.steps)
        rows.append(row(f"{args.sessions} sessions at once", many))
    finally:
        stop(web)
        stop(worker)
    print(
        f"\nLive sessions on loopback: {args.server} ({args.web_workers} workers x "
        f"{args.threads} threads), store {args.store}, {args.steps} steps per session, "
        f"{os.cpu_count()} cores\n"
    )
    print("| sessions | round trip median (ms) | p99 (ms) | steps | steps/s together |")
    print("|---|---|---|---|---|")
    for name, med, p99, n, rate in rows:
        print(f"| {name} | {med} | {p99} | {n} | {rate:.0f} |")
    single, together = rows[0][4], rows[1][4]
    print(
        f"\n{args.sessions} sessions together keep {100 * together / single:.0f} % of one "
        f"session's throughput (target >= 80 %); one session {single:.0f} steps/s "
        "(target >= 500)"
    )


if __name__ == "__main__":
    main()
