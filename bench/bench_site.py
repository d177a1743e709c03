"""A building of 200 loops: the health figures of a week of trends per loop, and the league.

    .venv/bin/python bench/bench_site.py [--loops 200] [--days 7] [--repeat 5]

Builds 200 loops (assessment.measured.loop_synthetic: half of them fine, the others oscillating,
saturated or sluggish, in turn), each with a simulated week at 60 s written as a BMS trend CSV.
Prints the time per loop-week of the health figures, read from the CSV (read, resample,
figures: what an upload costs) and from the arrays alone; then stores the 200 loops with
their trends' figures in a fresh SQLite database and times the league page, its JSON and the
portfolio report in the Django test client (the server's time, no network), median of
``--repeat`` requests. Goals: 200 loop-weeks in under 60 s on one process; the league page
of 200 loops under 300 ms.

With ``--nightly N`` it then re-assesses N loops of the bundled FOPDT type (its plan: 8
scenarios each) as the nightly check starts them (``webapp.loops.schedule.run_due``), on one
real Celery worker with 1 and then 2 processes over the Redis of REDIS_URL (default
redis://127.0.0.1:6379/13), and prints the scenarios per second and their ratio (the goal: at
least 1.7 from 1 to 2 processes).
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
TMP = Path(tempfile.mkdtemp(prefix="loopcheck-bench-site-"))
os.environ.setdefault("LOOPCHECK_VAR_DIR", str(TMP / "var"))
os.environ.setdefault("DATABASE_URL", f"sqlite:///{TMP / 'bench.sqlite3'}")
os.environ.setdefault("DJANGO_SETTINGS_MODULE", "webapp.settings")
os.environ["LOOPCHECK_QUEUE"] = f"loopcheck-bench-{os.getpid()}"
os.environ.setdefault("REDIS_URL", "redis://127.0.0.1:6379/13")

import django  # noqa: E402

django.setup()

from django.contrib.auth import get_user_model  # noqa: E402
from django.core.management import call_command  # noqa: E402
from django.test import Client  # noqa: E402
from django.utils import timezone  # noqa: E402

from assessment.measured import loop_synthetic  # noqa: E402
from assessment.measured.health import HealthOptions, loop_health  # noqa: E402
from webapp.assessments.management.commands.serve import worker_command  # noqa: E402
from webapp.assessments.models import Assessment, Status  # noqa: E402
from webapp.loops import records, schedule, watching  # noqa: E402
from webapp.loops.models import LoopTrend  # noqa: E402
from webapp.sites.models import Membership, Role, Site  # noqa: E402

KINDS = ("fine", "oscillating", "fine", "saturated", "fine", "sluggish")


def build_trends(n: int, days: float) -> list[tuple[str, dict, Path]]:
    out = []
    for k in range(n):
        kind = KINDS[k % len(KINDS)]
        signals = loop_synthetic.simulate(kind, days=days, seed=k)
        points = {"y": f"L{k}.T", "u": f"L{k}.u", "r": f"L{k}.Tsp"}
        path = loop_synthetic.write_csv(TMP / f"loop{k}.csv", signals, points=points)
        out.append((kind, signals, path))
    return out


class _Loop:
    """What watching.health_of reads of a loop."""

    def __init__(self, k: int):
        self.points = {
            key: {"name": f"L{k}.{p}"} for key, p in (("y", "T"), ("u", "u"), ("r", "Tsp"))
        }
        self.controller = {"u_min": 0.0, "u_max": 100.0}
        self.band = 0.5


def time_health(trends, days: float) -> list[tuple[str, float, float]]:
    t0, c0 = time.perf_counter(), time.process_time()
    for _, s, _ in trends:
        loop_health(s["t"], s["y"], s["r"], s["u"], options=HealthOptions(band=0.5))
    arrays, arrays_cpu = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    figures = []
    for k, (_, _, path) in enumerate(trends):
        figures.append(watching.health_of(_Loop(k), path))
    from_csv, from_csv_cpu = time.perf_counter() - t0, time.process_time() - c0
    weeks = len(trends) * days / 7.0
    return [
        ("health figures from the arrays", arrays, arrays_cpu / weeks),
        ("read + resample + figures from the CSV", from_csv, from_csv_cpu / weeks),
    ], figures


def store_site(trends, figures):
    call_command("migrate", verbosity=0)
    site = Site.objects.create(name="Bench building")
    user = get_user_model().objects.create_user("bench", password="bench-pw-123")
    Membership.objects.create(user=user, site=site, role=Role.VIEWER)
    for k, ((kind, _, path), (health, start, stop)) in enumerate(zip(trends, figures, strict=True)):
        loop = records.create(
            {
                "name": f"Loop {k:03d} ({kind})",
                "equipment": f"AHU-{k // 10}",
                "kp": 8,
                "ti": 900,
                "y_point": f"L{k}.T",
                "u_point": f"L{k}.u",
                "r_point": f"L{k}.Tsp",
                "tags": "heating" if k % 2 else "cooling",
            },
            site,
            None,
        )
        LoopTrend.objects.create(
            loop=loop,
            name=path.name,
            sha256="0" * 64,
            health=health,
            start=datetime.fromtimestamp(start, UTC),
            stop=datetime.fromtimestamp(stop, UTC),
        )
    return site, user


def time_pages(site, user, repeat: int) -> list[tuple[str, float]]:
    c = Client()
    c.force_login(user)
    out = []
    for label, url in (
        ("league page", f"/loops/?site={site.pk}"),
        ("league JSON", f"/loops/league.json?site={site.pk}"),
        ("league CSV", f"/loops/league.csv?site={site.pk}"),
        ("portfolio report", f"/loops/report/?site={site.pk}"),
    ):
        c.get(url)  # warm: templates compiled, connections open
        times, cpu = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            r = c.get(url)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            assert r.status_code == 200, (url, r.status_code)
        out.append((label, statistics.median(times), statistics.median(cpu)))
    return out


def nightly(site, n_loops: int, processes: int) -> tuple[float, int, int]:
    """Wall time (s), scenarios done and runs failed of the re-assessment of ``n_loops`` new
    FOPDT loops on one worker of ``processes`` processes."""
    loops = [
        records.create(
            {
                "name": f"Nightly {processes}-{k}",
                "system": "fopdt",
                "kp": 2.0,
                "ti": 120,
                "y_point": "y",
                "r_point": "r",
                "every_days": 1,
            },
            site,
            None,
        )
        for k in range(n_loops)
    ]
    log = open(TMP / f"worker-{processes}.log", "w")  # noqa: SIM115 - the child writes to it
    worker = subprocess.Popen(
        worker_command(processes, loglevel="WARNING", lean=True),
        cwd=ROOT,
        env=dict(os.environ),
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        time.sleep(8)  # the worker imports and forks its pool
        t0 = time.perf_counter()
        runs = schedule.run_due(loops, now=timezone.now())
        ids = [r.assessment_id for r in runs]
        ended = (Status.DONE, Status.FAILED)
        while Assessment.objects.filter(pk__in=ids).exclude(status__in=ended).exists():
            time.sleep(0.5)
        wall = time.perf_counter() - t0
        done = Assessment.objects.filter(pk__in=ids)
        scenarios = sum(a.results.filter(status="ok").count() for a in done)
        failed = done.filter(status=Status.FAILED).count()
        return wall, scenarios, failed
    finally:
        os.killpg(worker.pid, signal.SIGTERM)
        try:
            worker.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(worker.pid, signal.SIGKILL)
            worker.wait(timeout=30)
        log.close()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--loops", type=int, default=200)
    parser.add_argument("--days", type=float, default=7.0)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--nightly", type=int, default=0, help="loops re-assessed (e.g. 50)")
    args = parser.parse_args()
    t0 = time.perf_counter()
    trends = build_trends(args.loops, args.days)
    print(
        f"{args.loops} loops, {args.days:g} days at 60 s each: simulated and written in "
        f"{time.perf_counter() - t0:.1f} s\n"
    )
    rows, figures = time_health(trends, args.days)
    print(f"{'health figures':42s} {'total s':>9s} {'CPU ms per loop-week':>21s}")
    for label, total, per in rows:
        print(f"{label:42s} {total:9.2f} {per * 1000:21.1f}")
    site, user = store_site(trends, figures)
    print(f"\n{'page (' + str(args.loops) + ' loops)':42s} {'median ms':>9s} {'CPU ms':>9s}")
    for label, median, cpu in time_pages(site, user, args.repeat):
        print(f"{label:42s} {median * 1000:9.1f} {cpu * 1000:9.1f}")
    if args.nightly:
        print(f"\n{'nightly re-assessment':42s} {'wall s':>9s} {'scenarios':>9s} {'per s':>9s}")
        rates = {}
        for processes in (1, 2):
            wall, scenarios, failed = nightly(site, args.nightly, processes)
            rates[processes] = scenarios / wall
            label = f"{args.nightly} loops, {processes} worker process(es), {failed} failed"
            print(f"{label:42s} {wall:9.1f} {scenarios:9d} {rates[processes]:9.2f}")
        print(f"throughput ratio 2 : 1 processes: {rates[2] / rates[1]:.2f}")
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f} (on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
