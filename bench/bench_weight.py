"""The weight of what a reader downloads for one run: report.html as the command line wrote it
and as this checkout writes it again from the same results.json, and the results page and the
facility manager's report of the same run stored in the web app (HTML plus the scripts and
stylesheets it links), in bytes.

    .venv/bin/python -m assessment run examples/reheater-pump-loop.json --out DIR --workers 2
    .venv/bin/python bench/bench_weight.py DIR

Uses a temporary SQLite database; the run's scenarios are stored as a worker stores them.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
TMP = Path(tempfile.mkdtemp(prefix="loopcheck-bench-weight-"))
os.environ.setdefault("LOOPCHECK_VAR_DIR", str(TMP / "var"))
os.environ["DATABASE_URL"] = f"sqlite:///{TMP / 'bench.sqlite3'}"
os.environ.setdefault("DJANGO_SETTINGS_MODULE", "webapp.settings")

import django  # noqa: E402

django.setup()

from django.contrib.auth import get_user_model  # noqa: E402
from django.contrib.staticfiles import finders  # noqa: E402
from django.core.management import call_command  # noqa: E402
from django.test import Client  # noqa: E402
from django.utils import timezone  # noqa: E402

from assessment.report.html import report_html  # noqa: E402
from webapp.assessments import workflow  # noqa: E402
from webapp.assessments.models import Assessment, Status  # noqa: E402
from webapp.sites.models import Membership, Role, Site  # noqa: E402

_LINKED = re.compile(r'<(?:script[^>]*\ssrc|link[^>]*\shref)="/static/([^"?]+)[^"]*"')


def stored(results: dict) -> Assessment:
    """The CLI's results as a done assessment of a new site."""
    call_command("migrate", verbosity=0)
    user = get_user_model().objects.create_user("bench", password="bench-pw-1")
    site = Site.objects.create(name="Bench site")
    Membership.objects.create(user=user, site=site, role=Role.ENGINEER)
    config = results["config"]
    a = Assessment.objects.create(
        site=site,
        name=config.get("name") or "run",
        config=config,
        created_by=user,
        status=Status.DONE,
        run_token="t" * 32,
        resolved_config=config,
        plan=[{"index": s["index"], "parameters": s["parameters"]} for s in results["scenarios"]],
        parameter_names=results["parameter_names"],
        n_scenarios=len(results["scenarios"]),
        seed=results.get("seed"),
        version=results.get("version") or "",
        fmu_sha256=results.get("fmu_sha256") or "",
        summary=results["summary"],
        started_at=timezone.now(),
        finished_at=timezone.now(),
    )
    for s in results["scenarios"]:
        workflow.store_scenario(a.pk, s)
    workflow.store_suggested_runs(a.pk, results["scenarios"])
    return a, user


def page_weight(client: Client, url: str) -> tuple[int, dict[str, int]]:
    """(bytes of the page's HTML, {static file: bytes} of what it links)."""
    response = client.get(url)
    assert response.status_code == 200, (url, response.status_code)
    html = response.content.decode()
    linked = {}
    for name in dict.fromkeys(_LINKED.findall(html)):
        path = finders.find(name)
        linked[name] = Path(path).stat().st_size if path else 0
    return len(response.content), linked


def with_timeseries(out: Path, results: dict) -> dict:
    """results.json with each scenario's trajectories from timeseries/scenario_NNN.csv, as the
    command line had them when it wrote report.html."""
    import csv

    for s in results["scenarios"]:
        path = out / "timeseries" / f"scenario_{s['index']:03d}.csv"
        if not path.exists():
            continue
        with path.open() as f:
            rows = list(csv.DictReader(f))
        if not rows:
            continue
        column = {k: [float(r[k]) if r[k] else float("nan") for r in rows] for k in rows[0]}
        for part, prefix in (("tested", "tested"), ("reference", "optimal")):
            if s.get(part) and f"{prefix}_y" in column:
                s[part]["trajectory"] = {
                    "t": column["time"],
                    "r": column["r"],
                    "y": column[f"{prefix}_y"],
                    "u": column[f"{prefix}_u"],
                }
        if "suggested_y" in column:
            s.setdefault("suggested", {})["trajectory"] = {
                "t": column["time"],
                "r": column["r"],
                "y": column["suggested_y"],
                "u": column["suggested_u"],
            }
    return results


def main() -> None:
    out = Path(sys.argv[1])
    results = json.loads((out / "results.json").read_text())
    written = (out / "report.html").stat().st_size
    again = len(report_html(with_timeseries(out, json.loads(json.dumps(results)))).encode())
    print(f"report.html as the command line wrote it   {written:>10,d} bytes")
    print(f"report.html written again by this checkout {again:>10,d} bytes")
    a, user = stored(with_timeseries(out, results))
    c = Client()
    c.force_login(user)
    for what, url in (
        ("results page", f"/assessments/{a.pk}/"),
        ("facility manager's report", f"/assessments/{a.pk}/report/"),
    ):
        html, linked = page_weight(c, url)
        total = html + sum(linked.values())
        print(f"\n{what} {url}: {total:,d} bytes in {1 + len(linked)} requests")
        print(f"  {'HTML':40s} {html:>10,d}")
        for name, size in linked.items():
            print(f"  {name:40s} {size:>10,d}")


if __name__ == "__main__":
    main()
