"""Command line: ``python -m assessment {schema,validate,run}``.

``run CONFIG.json --out DIR [--workers N]`` writes DIR/results.json, DIR/scenarios.csv,
DIR/timeseries/scenario_NNN.csv (tested and optimal runs) and a self-contained DIR/report.html.
Exit codes: 0 done, 2 invalid config or unusable FMU, 1 anything else.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from assessment import __version__, kpi, outcome, pipeline
from assessment.config import load_config, schema
from assessment.errors import ConfigError, LoopcheckError
from assessment.workers import Workers
from assessment.workers import pool as workers_pool

EXIT_OK, EXIT_FAILED, EXIT_INVALID = 0, 1, 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m assessment",
        description="Simulation-based assessment of closed-loop controllers against an FMU.",
    )
    parser.add_argument("--version", action="version", version=f"loopcheck {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("schema", help="print the JSON Schema of a config")
    p_val = sub.add_parser("validate", help="check a config; exit 0, or 2 with every error")
    p_val.add_argument("config", type=Path)
    p_run = sub.add_parser("run", help="run an assessment and write its results")
    p_run.add_argument("config", type=Path)
    p_run.add_argument("--out", type=Path, required=True, help="output folder")
    p_run.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p_run.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    if args.command == "schema":
        json.dump(schema(), sys.stdout, indent=2)
        sys.stdout.write("\n")
        return EXIT_OK
    if args.command == "validate":
        try:
            cfg = load_config(args.config)
        except ConfigError as exc:
            _print_config_errors(args.config, exc)
            return EXIT_INVALID
        print(f"{args.config}: valid ({cfg.doe.n_scenarios} scenarios, {cfg.doe.method})")
        return EXIT_OK
    try:
        return run(args.config, args.out, workers=args.workers, progress=not args.quiet)
    except OSError as exc:  # e.g. an output folder that cannot be written
        print(
            f"cannot write the results: {exc.filename or ''} {exc.strerror or exc}", file=sys.stderr
        )
        return EXIT_FAILED


def _print_config_errors(path: Path, exc: ConfigError) -> None:
    print(f"{path}: invalid config", file=sys.stderr)
    for issue in exc.issues:
        print(f"  {issue.pointer or '/'}: {issue.message}", file=sys.stderr)


def run(config_path: Path, out: Path, *, workers: int = 1, progress: bool = True) -> int:
    """Plan, run every scenario (in ``workers`` processes), summarise, write the outputs."""
    try:
        planned = pipeline.plan(config_path)
    except ConfigError as exc:
        _print_config_errors(config_path, exc)
        return EXIT_INVALID
    except LoopcheckError as exc:
        print(f"{config_path}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    config, scenarios = planned["config"], planned["scenarios"]
    results = []
    bar = _progress(len(scenarios), enabled=progress)
    series_dir = out / "timeseries"
    series_dir.mkdir(parents=True, exist_ok=True)
    processes = max(1, min(workers, len(scenarios)))
    # The imports of the summary and the report run in a thread on a core that would idle
    # otherwise: from the start in a single process (its simulations run compiled, without the
    # GIL), once fewer scenarios are left than workers with a pool.
    warm = threading.Thread(target=_warm_up_tail, daemon=True)
    with workers_pool(processes) as pool:
        if pool is None:
            warm.start()
        for result in _run_all(pool, config, scenarios, series_dir):
            results.append(result)
            if warm.ident is None and len(scenarios) - len(results) < processes:
                warm.start()
            bar.update(1)
            if result["status"] != "ok":
                bar.write(f"scenario {result['index']} failed: {result['error']['message']}")
        bar.close()
        results.sort(key=lambda s: s["index"])
        # The suggestion's polish and verification re-simulate every scenario: each on the
        # worker that ran it.
        mapper = None if pool is None else pool.map_by_key
        summary = pipeline.summarize(config, results, map_fn=mapper)
    warm.join()
    write_outputs(out, planned, results, summary, series=False)
    _print_summary(out, summary)
    return EXIT_OK


def _scenario_key(parameters: dict) -> str:
    """A scenario's key: its parameters as ``pipeline.summarize`` passes them to
    ``pipeline.evaluate_candidates`` (second argument)."""
    return json.dumps(dict(parameters), sort_keys=True)


def _run_all(
    pool: Workers | None, config: dict, scenarios: list[dict], series_dir: Path
) -> Iterator[dict]:
    if pool is None:
        for s in scenarios:
            yield _run_and_write(config, s, series_dir)
        return
    calls = [(config, s, series_dir) for s in scenarios]
    keys = [_scenario_key(s["parameters"]) for s in scenarios]
    yield from pool.run_each(_run_and_write, calls, keys)


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def write(self, text: str) -> None:
        print(text, file=sys.stderr)

    def close(self) -> None:
        pass


def _progress(total: int, *, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit="scenario", desc="scenarios", file=sys.stderr)


def write_outputs(
    out: Path,
    planned: dict,
    results: list[dict],
    summary: dict,
    *,
    series: bool = True,
) -> None:
    """results.json (without the long series), scenarios.csv, report.html and, unless
    ``series`` is false (they were written as the scenarios finished), timeseries/*.csv."""
    from assessment import report

    out.mkdir(parents=True, exist_ok=True)
    if series:
        (out / "timeseries").mkdir(exist_ok=True)
        for s in results:
            write_series(out / "timeseries", s)
    slim = [outcome.public(_without_trajectories(s)) for s in results]
    document = {
        "version": planned["version"],
        "fmu_sha256": planned["fmu_sha256"],
        "seed": planned["seed"],
        "config": planned["config"],
        "parameter_names": planned["parameter_names"],
        "bounds": planned["bounds"],
        "warnings": planned["warnings"],
        "scenarios": slim,
        "summary": summary,
    }
    (out / "results.json").write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    _write_scenarios_csv(out / "scenarios.csv", planned["parameter_names"], results, summary)
    html = report.report_html({**document, "scenarios": results})
    (out / "report.html").write_text(html, encoding="utf-8")


def _warm_up_tail() -> None:
    """Import what the serial end of a run loads at first use (about 0.1 s): numpy.ma, which
    numpy's median imports (the summary's statistics), and the report's parts of plotly."""
    import numpy.ma  # noqa: F401

    from assessment import report

    report.load_report_tools()


def write_series(folder: Path, s: dict) -> None:
    """timeseries/scenario_NNN.csv of a finished scenario (nothing for a failed one)."""
    if s["status"] == "ok":
        _write_series(folder / f"scenario_{s['index']:03d}.csv", s)


def _without_trajectories(s: dict) -> dict:
    slim = dict(s)
    for key in ("tested", "reference"):
        if slim.get(key):
            slim[key] = {k: v for k, v in slim[key].items() if k != "trajectory"}
    return slim


def _write_series(path: Path, s: dict) -> None:
    tested, optimal = s["tested"]["trajectory"], s["reference"]["trajectory"]
    z_names = sorted(tested.get("z", {}))
    out_names = sorted(tested.get("outputs", {}))
    header = ["time", "r", "y_tested", "u_tested", "y_optimal", "u_optimal"]
    header += [f"z.{n}" for n in z_names] + [f"tested.{n}" for n in out_names]
    columns = [tested["t"], tested["r"], tested["y"], tested["u"], optimal["y"], optimal["u"]]
    columns += [tested["z"][n] for n in z_names] + [tested["outputs"][n] for n in out_names]
    table = np.array(columns, dtype=float).T  # None (a non-finite value) becomes nan
    with path.open("w", encoding="utf-8") as fh:
        np.savetxt(fh, table, delimiter=",", fmt="%.12g", header=",".join(header), comments="")


def _run_and_write(config: dict, scenario: dict, series_dir: Path) -> dict:
    """One scenario, its time series written by the process that ran it."""
    result = pipeline.run_scenario(config, scenario)
    write_series(series_dir, result)
    return result


def _write_scenarios_csv(path: Path, names: list[str], results: list[dict], summary: dict) -> None:
    kpi_names = list(kpi.ALL_NAMES)
    worst = set(summary.get("worst_cases") or [])
    header = ["index", "status", "feasible", *names, "eta", "worst_case"]
    header += ["kp_opt", "ti_opt", "td_opt"]
    header += [f"tested_{k}" for k in kpi_names] + [f"optimal_{k}" for k in kpi_names] + ["reason"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for s in results:
            o = outcome.of(s)
            ref = s["reference"] or {}
            tk = (s["tested"] or {}).get("kpis", {})
            rk = ref.get("kpis", {})
            row: list[Any] = [s["index"], o.status, o.feasible]
            row += [s["parameters"][n] for n in names]
            eta = s["eta"] if o.counted else None  # as the pages: no eta where none counts
            row += [eta, s["index"] in worst, ref.get("kp"), ref.get("ti"), ref.get("td")]
            row += [tk.get(k) for k in kpi_names] + [rk.get(k) for k in kpi_names]
            row += [o.reason]
            w.writerow(["" if v is None else v for v in row])


def _print_summary(out: Path, summary: dict) -> None:
    eta = summary["eta"]
    print(
        f"{summary['n_ok']} of {summary['n_scenarios']} scenarios done, "
        f"{summary['n_failed']} failed"
    )
    if eta["mean"] is not None:
        print(f"eta ({summary['kpi']}): mean {eta['mean']:.3f}, min {eta['min']:.3f}")
    sug = summary.get("suggestion")
    if sug:
        print(
            f"suggested PID: Kp = {sug['kp']:.4g} %/K, Ti = {sug['ti']:.4g} s, Td = {sug['td']:.4g} s"
        )
    ver = summary.get("verification")
    if ver and ver["mean_improvement"] is not None:
        print(
            f"verified mean {ver['kpi'].upper()} improvement: {100 * ver['mean_improvement']:.1f} %"
        )
    print(f"report: {os.path.abspath(out / 'report.html')}")
