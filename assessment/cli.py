"""Command line: ``python -m assessment {schema,validate,run,calibrate}``.

``run CONFIG.json --out DIR [--workers N]`` writes DIR/results.json, DIR/scenarios.csv,
DIR/timeseries/scenario_NNN.csv (tested and optimal runs) and a self-contained DIR/report.html.
``calibrate CONFIG.json --out DIR`` fits FMU parameters to a measured trend and writes
DIR/results.json, DIR/fit.csv and DIR/calibration.html (see ``assessment.measured.calibration``).
Exit codes (also in ``--help`` and the README): see :data:`EXIT_CODES`.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from assessment import __version__, pipeline, stopping
from assessment.acceptance import verdicts as acceptance
from assessment.advice import outcome
from assessment.advice.progress import TrackedMap
from assessment.config.loading import schema
from assessment.errors import ConfigError, LoopcheckError, SimulationError
from assessment.loop.sandbox import SandboxError
from assessment.measured import calibration, screening
from assessment.measured.calibration_config import load_calibration
from assessment.report import columns
from assessment.workers import Workers
from assessment.workers import pool as workers_pool

EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_NONE_ASSESSED = 0, 1, 2, 3

#: What each exit code of ``run`` and ``validate`` means.
EXIT_CODES = {
    EXIT_OK: "done (run: at least one scenario assessed)",
    EXIT_FAILED: "the results could not be written, or an unexpected error",
    EXIT_INVALID: "invalid config or unusable FMU (every problem is printed; nothing runs)",
    EXIT_NONE_ASSESSED: "run: no scenario could be assessed, every one failed or is infeasible "
    "(each cause is printed once; results.json, scenarios.csv and report.html are written "
    "all the same)",
}


def _print_warnings_once() -> None:
    """Python warnings (an FMU's quirks among them) reach stderr as one line each, worded as
    Loopcheck says things and once per text, not as source lines with a category name."""
    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        text = str(message)
        if text not in seen:
            seen.add(text)
            print(f"warning: {text}", file=sys.stderr)

    warnings.showwarning = show
    warnings.simplefilter("always", UserWarning)  # every text once, wherever it was raised


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m assessment",
        description="Simulation-based assessment of closed-loop controllers against an FMU.",
        epilog="exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()),
    )
    parser.add_argument("--version", action="version", version=f"loopcheck {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("schema", help="print the JSON Schema of a config")
    p_val = sub.add_parser(
        "validate", help="check a config and its FMU; exit 0, or 2 with every error"
    )
    p_val.add_argument("config", type=Path)
    p_run = sub.add_parser("run", help="run an assessment and write its results")
    p_run.add_argument("config", type=Path)
    p_run.add_argument("--out", type=Path, required=True, help="output folder")
    p_run.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p_run.add_argument("--quiet", action="store_true", help="no progress bar")
    p_run.add_argument(
        "--time-limit",
        type=float,
        default=None,
        metavar="S",
        help="stop after S s of wall-clock time, writing what was done (default: the "
        "config's simulation.time_limit, else none)",
    )
    p_cal = sub.add_parser("calibrate", help="calibrate FMU parameters to a measured trend")
    p_cal.add_argument("config", type=Path)
    p_cal.add_argument("--out", type=Path, required=True, help="output folder")
    p_cal.add_argument("--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    _print_warnings_once()

    if args.command == "schema":
        json.dump(schema(), sys.stdout, indent=2)
        sys.stdout.write("\n")
        return EXIT_OK
    if args.command == "validate":
        try:
            cfg = pipeline.check(args.config)
        except ConfigError as exc:
            _print_config_errors(args.config, exc)
            return EXIT_INVALID
        print(f"{args.config}: valid ({cfg.doe.n_scenarios} scenarios, {cfg.doe.method})")
        return EXIT_OK
    try:
        if args.command == "calibrate":
            return calibrate(args.config, args.out, progress=not args.quiet)
        return run(
            args.config,
            args.out,
            workers=args.workers,
            progress=not args.quiet,
            time_limit=args.time_limit,
        )
    except OSError as exc:  # e.g. an output folder that cannot be written
        print(
            f"cannot write the results: {exc.filename or ''} {exc.strerror or exc}", file=sys.stderr
        )
        return EXIT_FAILED


def _print_config_errors(path: Path, exc: ConfigError) -> None:
    print(f"{path}: invalid config", file=sys.stderr)
    for issue in exc.issues:
        print(f"  {issue.pointer or '/'}: {issue.message}", file=sys.stderr)


def _load(loader, config_path: Path):
    """loader(config_path), or None after printing why the config cannot be used."""
    try:
        return loader(config_path)
    except ConfigError as exc:
        _print_config_errors(config_path, exc)
    except LoopcheckError as exc:
        print(f"{config_path}: {exc}", file=sys.stderr)
    return None


def run(
    config_path: Path,
    out: Path,
    *,
    workers: int = 1,
    progress: bool = True,
    time_limit: float | None = None,
) -> int:
    """Plan, run every scenario (in ``workers`` processes), summarise, write the outputs.

    SIGINT, SIGTERM and ``time_limit`` s (default: the config's simulation.time_limit) stop
    the run: the outputs are written all the same, with the scenarios done, those not run
    marked so, and "summary incomplete" instead of the suggestion."""
    planned = _load(pipeline.plan, config_path)
    if planned is None:
        return EXIT_INVALID
    config, scenarios = planned["config"], planned["scenarios"]
    if time_limit is None:
        time_limit = (config.get("simulation") or {}).get("time_limit")
    clock = stopping.Clock()
    results: list[dict] = []
    bar = _progress(len(scenarios), enabled=progress)
    series_dir = out / "timeseries"
    series_dir.mkdir(parents=True, exist_ok=True)
    processes = max(1, min(workers, len(scenarios)))
    # The imports of the summary and the report run in a thread on a core that would idle
    # otherwise: from the start in a single process (its simulations run compiled, without the
    # GIL), once fewer scenarios are left than workers with a pool.
    warm = threading.Thread(target=_warm_up_tail, daemon=True)
    stopped: str | None = None
    # Every simulation runs in a sandboxed worker process, with one worker too: a scenario that
    # crashes its process, hangs or exceeds a limit fails with that reason, the others go on.
    began = time.monotonic()
    scenarios_s = None
    tracked = TrackedMap(None, _summary_reporter(bar, enabled=progress))
    with workers_pool(processes) as pool:
        tracked.inner = pool.map_by_key
        try:
            with stopping.stoppable(time_limit):
                for result in _run_all(pool, config, scenarios, series_dir):
                    results.append(result)  # kept should the run be stopped
                    if warm.ident is None and len(scenarios) - len(results) < processes:
                        warm.start()
                    bar.update(1)
                scenarios_s = time.monotonic() - began
                summary = _summarize(config, results, pool, bar, tracked, clock, enabled=progress)
        except stopping.RunStopped as exc:
            stopped = exc.why
    with stopping.shielded():
        if stopped is not None:
            bar.close()
            results, summary = _stopped_summary(config, scenarios, results, stopped, clock)
        for s in results:  # the suggestion's runs, and a new optimal run where the cross-check
            # replaced a reference
            if s.get("suggested") or (s.get("reference") or {}).get("beaten_by") is not None:
                write_series(series_dir, s)
        _join(warm)
        write_outputs(out, planned, results, summary, series=False)
    _print_summary(out, summary, results)
    _print_times(began, scenarios_s, tracked, processes)
    if results and summary["n_ok"] - summary["n_infeasible"] == 0:
        return EXIT_NONE_ASSESSED
    return EXIT_OK


def _join(thread: threading.Thread) -> None:
    if thread.ident is not None:  # started
        thread.join()


def _summarize(
    config: dict, results: list[dict], pool: Workers, bar, tracked: TrackedMap, clock, *, enabled
):
    """The summary, its re-simulations on the workers that ran their scenarios (``tracked``
    reports each stage's progress, stderr, unless not ``enabled``)."""
    bar.close()
    results.sort(key=lambda s: s["index"])
    if enabled:
        print(
            f"summary: {len(results)} scenarios done ({clock.elapsed():.0f} s); cross-check, "
            "suggestion, holdout, falsification and verification follow",
            file=sys.stderr,
            flush=True,
        )
    try:
        return pipeline.summarize(config, results, map_fn=tracked)
    except SandboxError as exc:
        bar.write(f"no suggestion: its re-simulations failed: {exc.message}")
        return pipeline.summary_without_suggestion(config, results, exc)


def _print_times(began: float, scenarios_s: float | None, tracked: TrackedMap, processes: int):
    """The wall time of the scenarios and of the summary, and the summary's stages."""
    if scenarios_s is None:  # stopped before every scenario was done
        return
    summary_s = time.monotonic() - began - scenarios_s
    print(
        f"wall time: scenarios {scenarios_s:.1f} s, summary {summary_s:.1f} s "
        f"({processes} worker process{'es' if processes > 1 else ''})"
    )
    tracked._clock()
    stages = sorted(tracked.seconds.items(), key=lambda kv: -kv[1])
    print("summary stages: " + ", ".join(f"{name} {t:.1f} s" for name, t in stages if t >= 0.05))


def _stopped_summary(
    config: dict, scenarios: list[dict], results: list[dict], why: str, clock
) -> tuple[list[dict], dict]:
    """The results of a stopped run (those not run marked so) and its summary: counts and
    eta statistics of what was done, and "summary incomplete" instead of the suggestion."""
    ran = {s["index"] for s in results}
    skipped = [s for s in scenarios if s["index"] not in ran]
    not_run = SimulationError(f"not run: the run was {why}", code="run_stopped")
    results = sorted(
        [*results, *(pipeline.failed_result(s, not_run) for s in skipped)],
        key=lambda s: s["index"],
    )
    what = (
        f"{len(skipped)} of {len(scenarios)} scenarios not run"
        if skipped
        else "every scenario done"
    )
    note = (
        f"summary incomplete: the run was {why} after {clock.elapsed():.0f} s ({what}); no "
        "suggestion, holdout or verification"
    )
    summary = pipeline.summary_without_suggestion(
        config, results, SimulationError(note, code="summary_incomplete")
    )
    summary["warnings"] = [note, *summary.get("warnings", [])]
    return results, summary


def calibrate(config_path: Path, out: Path, *, progress: bool = True) -> int:
    """Load a calibration config with its trend, calibrate, write the outputs."""
    # Loaded here, not at the top: with its plotly figures it adds 0.1 to 0.2 s of CPU time to
    # every start of the command line (importing assessment.cli with and without it, best of
    # 15), and only calibrate uses it.
    from assessment.measured import calibration_report

    setup = _load(load_calibration, config_path)
    if setup is None:
        return EXIT_INVALID
    for note in setup.notes:
        print(f"trend: {note}", file=sys.stderr)

    def report(info: dict) -> None:
        if info["phase"] == "screening":
            print(f"[{info['stage']}] screening {info['done']}/{info['total']}", file=sys.stderr)
        else:
            print(
                f"[{info['stage']}] simulation {info['evaluations']}: "
                f"objective {info['objective']:.5g}",
                file=sys.stderr,
            )

    result = calibration.calibrate(setup, progress=report if progress else None)
    calibration_report.write(out, result, setup)
    _print_calibration(out, result)
    return EXIT_OK


def _print_calibration(out: Path, result: dict) -> None:
    print(f"{result['simulations']} simulations, {result['wall_time']:.1f} s")
    print("\n".join(screening.lines(result["screening"])) or "screening: off")
    for name, p in result["parameters"].items():
        se = p["standard_error"]
        spread = "" if se is None else f" +- {se:.2g}"
        note = "" if p["identifiable"] is not False else f"  weakly identifiable: {p['reason']}"
        print(f"{name} = {p['value']:.6g}{spread} (start {p['start']:.6g}){note}")
    for part in ("calibration", "validation"):
        values = result["nrmse"].get(part)
        if values:
            text = ", ".join(f"{k} {v:.4f}" for k, v in values.items())
            print(f"NRMSE on {part} data: {text}")
    print(f"plot: {os.path.abspath(out / 'calibration.html')}")


def _scenario_list(indices: Sequence[int]) -> str:
    shown = ", ".join(str(i) for i in indices[:10])
    more = f" and {len(indices) - 10} more" if len(indices) > 10 else ""
    return f"scenario{'s' if len(indices) > 1 else ''} {shown}{more}"


def failure_causes(results: Sequence[dict]) -> list[tuple[str, list[int]]]:
    """The distinct reasons of the failed scenarios, each with the scenarios it failed, in
    the order of their first scenario. Reasons that differ only in their figures (the time
    of the failure, a value) are one cause, told by the message of its first scenario."""
    causes: dict[str, tuple[str, list[int]]] = {}
    for s in sorted(results, key=lambda s: s["index"]):
        if s["status"] != "ok":
            message = s["error"]["message"]
            key = f"{s['error'].get('code')}:{_FIGURES.sub('#', message)}"
            causes.setdefault(key, (message, []))[1].append(s["index"])
    return list(causes.values())


_FIGURES = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _scenario_key(parameters: dict) -> str:
    """A scenario's key: its parameters as ``pipeline.summarize`` passes them to
    ``pipeline.evaluate_candidates`` (second argument)."""
    return json.dumps(dict(parameters), sort_keys=True)


def _run_all(
    pool: Workers, config: dict, scenarios: list[dict], series_dir: Path
) -> Iterator[dict]:
    calls = [(config, s, series_dir) for s in scenarios]
    keys = [_scenario_key(s["parameters"]) for s in scenarios]

    def failed(call: tuple, error: SandboxError) -> dict:
        return pipeline.failed_result(call[1], error)

    yield from pool.run_each(_run_and_write, calls, keys, on_failure=failed)


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def write(self, text: str) -> None:
        print(text, file=sys.stderr)

    def close(self) -> None:
        pass


def _summary_reporter(bar, *, enabled: bool):
    """Each new stage or count of the summary's progress as a line on stderr ('summary:
    suggestion: holdout 16 of 50'), at most one a second within a stage."""
    last = {"text": None, "stage": None, "t": 0.0}

    def report(p) -> None:
        if not enabled:
            return
        now = time.monotonic()
        text = p.text()
        if text == last["text"] or (p.stage == last["stage"] and now - last["t"] < 1.0):
            return
        last.update(text=text, stage=p.stage, t=now)
        # The scenarios' bar is closed by then: a plain line, where the first one went.
        print(f"summary: {text}", file=sys.stderr, flush=True)

    return report


def _progress(total: int, *, enabled: bool):
    if not enabled:
        return _NoBar()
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
    # Loaded here, not at the top: with plotly's writers it adds 0.1 to 0.2 s of CPU time to
    # every start of the command line (importing assessment.cli with and without it, best of
    # 15), which schema, validate and calibrate do not need; a run loads it in a spare thread
    # (_warm_up_tail) while its last scenarios run.
    from assessment.report import html as report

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
    # Importing them is this function's work: it runs in a thread while the last scenarios run.
    import numpy.ma  # noqa: F401

    from assessment.report import html as report

    report.load_report_tools()


def write_series(folder: Path, s: dict) -> None:
    """timeseries/scenario_NNN.csv of a finished scenario (nothing for a failed one)."""
    if s["status"] == "ok":
        _write_series(folder / f"scenario_{s['index']:03d}.csv", s)


def _without_trajectories(s: dict) -> dict:
    slim = dict(s)
    for key in ("tested", "reference", "suggested"):
        if slim.get(key):
            slim[key] = {k: v for k, v in slim[key].items() if k != "trajectory"}
    return slim


def _write_series(path: Path, s: dict) -> None:
    runs = {"tested": s["tested"]["trajectory"], "reference": s["reference"]["trajectory"]}
    if s.get("suggested"):
        runs["suggested"] = s["suggested"]["trajectory"]
    header, series = columns.series_columns(runs)
    table = np.array(series, dtype=float).T  # None (a non-finite value) becomes nan
    with path.open("w", encoding="utf-8") as fh:
        np.savetxt(fh, table, delimiter=",", fmt="%.12g", header=",".join(header), comments="")


def _run_and_write(config: dict, scenario: dict, series_dir: Path) -> dict:
    """One scenario, its time series written by the process that ran it."""
    result = pipeline.run_scenario(config, scenario)
    write_series(series_dir, result)
    return result


def _write_scenarios_csv(path: Path, names: list[str], results: list[dict], summary: dict) -> None:
    """scenarios.csv: the scenario table of ``assessment.report.columns``, as the web app and the API
    give it."""
    header, rows = columns.scenario_table(names, results, summary)
    path.write_text(columns.csv_text(header, rows), encoding="utf-8")


def eta_text(eta: float) -> str:
    """An eta for the command line: three decimals, or two significant digits below 0.01
    (1.3e-05, never 0.000 for a controller that reaches a hundred-thousandth of the optimum)."""
    return f"{eta:.3f}" if eta == 0 or abs(eta) >= 0.01 else f"{eta:.2g}"


def _print_summary(out: Path, summary: dict, results: Sequence[dict]) -> None:
    eta = summary["eta"]
    print(
        f"{summary['n_ok']} of {summary['n_scenarios']} scenarios done, "
        f"{summary['n_failed']} failed"
    )
    sys.stdout.flush()
    notes = summary.get("warnings") or []
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    for reason, indices in failure_causes(results):  # each cause once, not per scenario
        if any(reason in note for note in notes):
            continue
        which = "every scenario" if len(indices) == len(results) else _scenario_list(indices)
        print(f"{which} failed: {reason}", file=sys.stderr)
    if eta["mean"] is not None:
        print(f"eta ({summary['kpi']}): mean {eta_text(eta['mean'])}, min {eta_text(eta['min'])}")
    sug = summary.get("suggestion")
    if sug:
        what = (
            "suggested PID"
            if sug.get("recommended")
            else "keep the tested controller; best PID found (NOT recommended)"
        )
        kp_unit = (summary.get("units") or {}).get("kp", "%/K")
        print(
            f"{what}: Kp = {sug['kp']:.4g} {kp_unit}, Ti = {sug['ti']:.4g} s, Td = {sug['td']:.4g} s"
        )
        held = summary.get("holdout")
        if held:
            print(f"holdout: {held['n_pass']} of {held['n']} operating points pass")
        if sug.get("statement"):
            print(sug["statement"])
    ver = summary.get("verification")
    if ver and ver["mean_improvement"] is not None:
        which = "" if (sug or {}).get("recommended") else " of the best set found (not applied)"
        print(
            f"verified mean {ver['kpi'].upper()} improvement{which}: "
            f"{100 * ver['mean_improvement']:.1f} %"
        )
    if summary.get("acceptance"):
        print("\n".join(acceptance.lines(summary["acceptance"])))
    print(f"report: {os.path.abspath(out / 'report.html')}")
