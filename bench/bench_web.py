"""Web layer figures: results page render time of a 100-scenario assessment, API list time, the
results page's load in Debian's chromium (until its three figures are drawn) with the partial
and with the full plotly.js, and a 20-scenario reheater assessment from start to done with a
real worker.

    .venv/bin/python bench/bench_web.py [--repeat 20] [--no-run] [--no-browser]

Uses a temporary SQLite database (or DATABASE_URL) and the broker of REDIS_URL (else the
embedded filesystem transport). The stored results of the render benchmark are synthetic but
shaped like real ones: reheater-length trajectories (3601 samples), 2 parameters, all KPIs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
TMP = Path(tempfile.mkdtemp(prefix="loopcheck-bench-web-"))
os.environ.setdefault("LOOPCHECK_VAR_DIR", str(TMP / "var"))
os.environ.setdefault("DATABASE_URL", f"sqlite:///{TMP / 'bench.sqlite3'}")
os.environ.setdefault("DJANGO_SETTINGS_MODULE", "webapp.settings")
os.environ["LOOPCHECK_QUEUE"] = f"loopcheck-bench-{os.getpid()}"

import django  # noqa: E402

django.setup()

import numpy as np  # noqa: E402
from django.contrib.auth import get_user_model  # noqa: E402
from django.core.management import call_command  # noqa: E402
from django.test import Client  # noqa: E402
from django.utils import timezone  # noqa: E402
from rest_framework.authtoken.models import Token  # noqa: E402

from assessment.advice import kpi  # noqa: E402
from webapp.assessments import workflow  # noqa: E402
from webapp.assessments.management.commands.serve import worker_command  # noqa: E402
from webapp.assessments.models import Assessment, Status  # noqa: E402
from webapp.sites.models import Membership, Role, Site  # noqa: E402

KPIS = kpi.ALL_NAMES


def synthetic_scenario(i: int, rng: np.random.Generator) -> dict:
    """A scenario result shaped like a reheater run (1800 s window at 1 s)."""
    t = np.arange(1800.0, 3601.0)
    r0, r1 = rng.uniform(290, 294), rng.uniform(294, 298)
    tau_t, tau_o = rng.uniform(600, 1500), rng.uniform(100, 300)
    r = np.full_like(t, r1)

    def run(tau):
        y = r1 - (r1 - r0) * np.exp(-(t - 1800) / tau)
        u = np.clip(20 + 60 * np.exp(-(t - 1800) / tau) + rng.normal(0, 0.2, t.size), 0, 100)
        return {
            "t": t.tolist(),
            "y": y.tolist(),
            "r": r.tolist(),
            "u": u.tolist(),
            "z": {"T_air_in": np.full_like(t, 288.0).tolist()},
            "outputs": {},
        }

    kt = {k: float(rng.uniform(1, 1e5)) for k in KPIS}
    ko = {k: v * rng.uniform(0.05, 0.9) for k, v in kt.items()}
    return {
        "index": i,
        "parameters": {"setpoint.initial": r0, "setpoint.final": r1, "T_air_in.value": 288.0},
        "status": "ok",
        "error": None,
        "warnings": [],
        "tested": {"kpis": kt, "trajectory": run(tau_t)},
        "reference": {
            "kp": float(rng.uniform(1, 50)),
            "ti": float(rng.uniform(30, 1500)),
            "td": float(rng.uniform(0, 20)),
            "fun": ko["itae"],
            "nfev": 150,
            "success": True,
            "message": "",
            "on_bound": [],
            "kpis": ko,
            "trajectory": run(tau_o),
        },
        "eta": ko["itae"] / kt["itae"],
    }


def make_world():
    call_command("migrate", verbosity=0)
    User = get_user_model()
    user = User.objects.create_user("bench", password="bench-pw-1")
    site = Site.objects.create(name="Bench site")
    Membership.objects.create(user=user, site=site, role=Role.ENGINEER)
    return user, site


def big_assessment(site, user, n=100) -> Assessment:
    rng = np.random.default_rng(1)
    scenarios = [synthetic_scenario(i, rng) for i in range(n)]
    etas = [s["eta"] for s in scenarios]
    worst = [int(i) for i in np.argsort(etas)[:5]]
    summary = {
        "n_scenarios": n,
        "n_ok": n,
        "n_failed": 0,
        "failed": [],
        "kpi": "itae",
        "eta": {
            "mean": float(np.mean(etas)),
            "median": float(np.median(etas)),
            "min": min(etas),
            "max": max(etas),
        },
        "worst_cases": worst,
        "cluster": None,
        "suggestion": {
            "kp": 11.2,
            "ti": 300.0,
            "td": 0.0,
            "td_dropped": True,
            "source": "cluster centre",
            "vendor": {"xp": 8.9, "tn": 300.0, "tv": 0.0, "kp": 11.2, "ki": 0.037, "kd": 0.0},
        },
        "verification": {
            "kpi": "itae",
            "scenarios": [
                {
                    "index": i,
                    "kpi_tested": s["tested"]["kpis"]["itae"],
                    "kpi_suggested": s["tested"]["kpis"]["itae"] * 0.2,
                    "kpi_optimal": s["reference"]["kpis"]["itae"],
                    "improvement": 0.8,
                }
                for i, s in enumerate(scenarios)
            ],
            "mean_improvement": 0.8,
            "median_improvement": 0.8,
            "worst_case_mean_improvement": 0.8,
        },
    }
    a = Assessment.objects.create(
        site=site,
        name="Bench 100",
        config={"system": "reheater-pump-loop"},
        created_by=user,
        status=Status.DONE,
        run_token="b" * 32,
        parameter_names=["setpoint.initial", "setpoint.final", "T_air_in.value"],
        n_scenarios=n,
        summary=summary,
        resolved_config={"simulation": {"initialization_time": 1800.0}},
        started_at=timezone.now(),
        finished_at=timezone.now(),
    )
    for s in scenarios:
        workflow.store_scenario(a.pk, s)
    return a


def timed(fn, repeat: int) -> list[float]:
    fn()  # warm caches (templates, imports)
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(1000 * (time.perf_counter() - t0))
    return out


def reheater_run(site, user) -> dict:
    """A 20-scenario reheater-pump-loop assessment started like the UI starts it."""
    from django.conf import settings

    cmd = worker_command(2, loglevel="WARNING", lean=True)
    log = open(TMP / "worker.log", "w")  # noqa: SIM115
    worker = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=dict(os.environ),
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        time.sleep(5)  # the worker imports and forks its pool
        c = Client()
        c.force_login(user)
        a = Assessment.objects.create(
            site=site,
            name="Reheater 20",
            created_by=user,
            config={
                "system": "reheater-pump-loop",
                "controller": {"type": "pid", "kp": 1.2, "ti": 130.0},
                "doe": {"n_scenarios": 20},
            },
        )
        t0 = time.perf_counter()
        c.post(f"/assessments/{a.pk}/start/")
        while True:
            a.refresh_from_db()
            if a.status in (Status.DONE, Status.FAILED) or time.perf_counter() - t0 > 300:
                break
            time.sleep(0.1)
        wall = time.perf_counter() - t0
        return {
            "status": a.status,
            "wall_s": wall,
            "n": a.results.count(),
            "eta_mean": (a.summary or {}).get("eta", {}).get("mean"),
            "improvement": ((a.summary or {}).get("verification") or {}).get("mean_improvement"),
            "broker": settings.CELERY_BROKER_URL.split("://")[0],
        }
    finally:
        os.killpg(worker.pid, 15)
        try:
            worker.wait(timeout=30)
        except subprocess.TimeoutExpired:  # a warm shutdown waits for a task in flight
            os.killpg(worker.pid, 9)
            worker.wait(timeout=30)


CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run"]


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serve(extra_env: dict) -> tuple[subprocess.Popen, str]:
    """gunicorn on the bench database (threads, as in production) and its base URL."""
    port = free_port()
    env = {**os.environ, **extra_env}
    proc = subprocess.Popen(
        [sys.executable, "-m", "gunicorn", "webapp.wsgi", "-b", f"127.0.0.1:{port}"]
        + ["-k", "gthread", "--threads", "4", "--log-level", "warning"],
        cwd=ROOT,
        env=env,
        start_new_session=True,
    )
    import urllib.request

    base = f"http://127.0.0.1:{port}"
    for _ in range(200):
        try:
            urllib.request.urlopen(f"{base}/login/", timeout=1)
            return proc, base
        except OSError:
            time.sleep(0.1)
    proc.kill()
    raise SystemExit("gunicorn did not start")


#: Set in the page before it loads: when each figure got drawn (performance.now(), ms).
MARKS = """
window.__drawn = {};
new MutationObserver(function () {
  document.querySelectorAll('.plot[data-drawn="1"]').forEach(function (e) {
    if (!window.__drawn[e.id]) window.__drawn[e.id] = performance.now();
  });
}).observe(document, { subtree: true, attributes: true, attributeFilter: ["data-drawn"] });
"""


def browser_loads(a: Assessment, repeat: int, *, full_plotly: bool) -> dict:
    """Milliseconds from navigation start until the results page's figure in view is drawn
    (the page is then interactive: the others draw in idle moments) and until all three are,
    cold (a new browser context: nothing cached) and warm (the same context again)."""
    from playwright.sync_api import sync_playwright

    proc, base = serve({"LOOPCHECK_PLOTLY_FULL": "1"} if full_plotly else {})
    drawn = "Object.keys(window.__drawn).length >= 3"
    times: dict[str, list[float]] = {"cold": [], "warm": [], "cold_all": [], "warm_all": []}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            for i in range(repeat + 1):  # the first round warms the server
                context = browser.new_context(viewport={"width": 1400, "height": 1000})
                context.add_init_script(MARKS)
                page = context.new_page()
                page.goto(f"{base}/login/")
                page.fill("#id_username", "bench")
                page.fill("#id_password", "bench-pw-1")
                page.click("#login-submit")
                page.wait_for_url(f"{base}/")
                for kind in ("cold", "warm"):
                    page.goto(f"{base}/assessments/{a.pk}/", wait_until="commit")
                    page.wait_for_function(drawn, timeout=60000, polling=10)
                    marks = sorted(page.evaluate("Object.values(window.__drawn)"))
                    if i:
                        times[kind].append(marks[0])
                        times[f"{kind}_all"].append(marks[-1])
                context.close()
            browser.close()
    finally:
        os.killpg(proc.pid, 15)
        proc.wait(timeout=30)
    from django.contrib.staticfiles import finders

    from webapp.assessments.templatetags.loopcheck import PLOTLY_BUNDLE, PLOTLY_FULL

    name = PLOTLY_FULL if full_plotly else PLOTLY_BUNDLE
    path = finders.find(name)
    out = {k: statistics.median(v) for k, v in times.items()}
    out.update({f"{k}_max": max(v) for k, v in times.items()})
    return {"plotly": name, "bytes": Path(path).stat().st_size if path else 0, **out}


def load_average() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--no-run", action="store_true", help="skip the reheater run with a worker")
    parser.add_argument("--no-browser", action="store_true", help="skip the chromium page loads")
    parser.add_argument("--browser-repeat", type=int, default=5)
    args = parser.parse_args()
    user, site = make_world()
    a = big_assessment(site, user)
    for i in range(60):
        Assessment.objects.create(
            site=site, name=f"list {i}", config={"system": "fopdt"}, created_by=user
        )
    c = Client()
    c.force_login(user)
    token = Token.objects.create(user=user).key
    api = Client(HTTP_AUTHORIZATION=f"Token {token}")

    def check(response):
        assert response.status_code == 200, response.status_code
        return response

    rows = [
        ("results page, 100 scenarios", lambda: check(c.get(f"/assessments/{a.pk}/"))),
        (
            "step response of one scenario (JSON)",
            lambda: check(c.get(f"/assessments/{a.pk}/scenarios/3/figure.json")),
        ),
        ("report page", lambda: check(c.get(f"/assessments/{a.pk}/report/"))),
        ("dashboard, 61 assessments", lambda: check(c.get("/"))),
        ("API list assessments (page of 50)", lambda: check(api.get("/api/assessments/"))),
        (
            "API scenarios list (page of 50)",
            lambda: check(api.get(f"/api/assessments/{a.pk}/scenarios/")),
        ),
        (
            "API KPI table CSV, 100 rows",
            lambda: check(api.get(f"/api/assessments/{a.pk}/kpis/?format=csv")),
        ),
        ("progress.json", lambda: check(c.get(f"/progress.json?ids={a.pk}"))),
    ]
    size = len(c.get(f"/assessments/{a.pk}/").content)
    print(
        f"\nServer-side response times, Django test client, {os.environ['DATABASE_URL'].split(':')[0]}, "
        f"{args.repeat} repeats (ms)"
    )
    print(f"{'request':42s} {'median':>8s} {'p95':>8s} {'max':>8s}")
    for name, fn in rows:
        times = sorted(timed(fn, args.repeat))
        p95 = times[min(len(times) - 1, int(round(0.95 * (len(times) - 1))))]
        print(f"{name:42s} {statistics.median(times):8.1f} {p95:8.1f} {times[-1]:8.1f}")
    print(f"(results page: {size / 1024:.0f} KiB of HTML with three figures)")
    if not args.no_browser:
        print(
            f"\nResults page of 100 scenarios in chromium (gunicorn, loopback): ms from navigation "
            f"start until the figure in view is drawn (interactive) and until all three are; "
            f"median (max) of {args.browser_repeat} loads; load average {load_average()}"
        )
        print(
            f"{'plotly.js':30s} {'MB':>5s} {'cold':>12s} {'warm':>12s} {'cold, all':>12s} "
            f"{'warm, all':>12s}"
        )
        for full in (False, True):
            r = browser_loads(a, args.browser_repeat, full_plotly=full)
            cells = [
                f"{r[k]:5.0f} ({r[k + '_max']:4.0f})"
                for k in ("cold", "warm", "cold_all", "warm_all")
            ]
            print(
                f"{r['plotly']:30s} {r['bytes'] / 1e6:5.2f} " + " ".join(f"{c:>12s}" for c in cells)
            )
        print(f"(load average after: {load_average()})")
    if not args.no_run:
        result = reheater_run(site, user)
        print(
            "\n20-scenario reheater-pump-loop assessment, started from the page, 2 worker processes"
        )
        print(
            f"{'broker':10s} {'status':8s} {'scenarios':>9s} {'wall (s)':>9s} {'eta mean':>9s} {'verified impr.':>15s}"
        )
        print(
            f"{result['broker']:10s} {result['status']:8s} {result['n']:9d} {result['wall_s']:9.1f} "
            f"{result['eta_mean'] or float('nan'):9.3f} {100 * (result['improvement'] or float('nan')):14.0f}%"
        )


if __name__ == "__main__":
    main()
