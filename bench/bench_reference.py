"""Reference optimisation: simulations needed to come within 1 % of the best known optimum.

The best known optimum of each scenario is the best of: a dense log-spaced grid over Kp, Ti, Td
followed by Nelder-Mead polishes from the best grid points (no budget), differential evolution
run to convergence, and the default method. Against it: the default
method (auto, as the pipeline runs it: one step test of the plant, tuning-rule starts, the search)
at its budget, over ``--seeds`` seeds, and scipy's differential evolution with default settings.
Prints a table; run
`python bench/bench_reference.py [CONFIG.json] [--scenarios N] [--budget B] [--seeds K]`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy import optimize

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from assessment import pipeline  # noqa: E402
from assessment.advice import analysis  # noqa: E402
from assessment.config import schema_rules  # noqa: E402
from assessment.config.loading import load_config  # noqa: E402
from assessment.loop.scenario import PreparedScenario  # noqa: E402
from assessment.reference import crosscheck  # noqa: E402
from assessment.reference.search import optimize_reference  # noqa: E402

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "examples" / "fopdt.json"


def best_known(objective, bounds, *, grid=(24, 24, 6)) -> tuple[float, tuple, int]:
    """Dense grid (log Kp, log Ti, linear Td) plus polishes: the best value found, its point and cost."""
    kps = np.geomspace(*bounds["kp"], grid[0])
    tis = np.geomspace(*bounds["ti"], grid[1])
    tds = (
        np.linspace(*bounds["td"], grid[2])
        if bounds["td"][1] > bounds["td"][0]
        else [bounds["td"][0]]
    )
    values = []
    for kp in kps:
        for ti in tis:
            for td in tds:
                values.append((objective(kp, ti, td), (kp, ti, td)))
    values.sort(key=lambda v: v[0])
    n = len(values)
    best_f, best_x = values[0]
    lo = np.array([math.log(bounds["kp"][0]), math.log(bounds["ti"][0]), bounds["td"][0]])
    hi = np.array([math.log(bounds["kp"][1]), math.log(bounds["ti"][1]), bounds["td"][1]])

    def f(s):
        nonlocal n
        n += 1
        s = np.clip(s, lo, hi)
        return objective(math.exp(s[0]), math.exp(s[1]), s[2])

    for _, x in values[:3]:
        s0 = np.array([math.log(x[0]), math.log(x[1]), x[2]])
        res = optimize.minimize(
            f,
            s0,
            method="Nelder-Mead",
            options={"xatol": 1e-6, "fatol": 1e-9 * best_f, "maxfev": 3000},
        )
        if res.fun < best_f:
            s = np.clip(res.x, lo, hi)
            best_f, best_x = float(res.fun), (math.exp(s[0]), math.exp(s[1]), float(s[2]))
    return best_f, best_x, n


def evaluations_to_within(trace: list[float], target: float) -> int | None:
    best = math.inf
    for i, f in enumerate(trace, 1):
        best = min(best, f)
        if best <= target:
            return i
    return None


def strict_best(prep, cfg, bounds, index: int) -> tuple[float, tuple, int, int | None]:
    """The grid-and-polish optimum and DE run to convergence of one scenario: the best value,
    its point, the grid's cost, and DE's simulations to within 1 % of the best."""

    def objective(kp, ti, td, trace=None):
        v = prep.index_value(cfg.reference_pid(kp, ti, td))
        if trace is not None:
            trace.append(v)
        return v

    f_best, x_best, n_best = best_known(objective, bounds)
    trace_de: list[float] = []
    de = optimize_reference(
        lambda *x, tr=trace_de: objective(*x, trace=tr),
        bounds=bounds,
        method="differential-evolution",
        max_evaluations=20000,
        seed=index,
    )
    if de.fun < f_best:
        f_best, x_best = de.fun, de.x
    return f_best, tuple(x_best), n_best, evaluations_to_within(trace_de, f_best * 1.01)


def cached_best(cache_path: Path | None, key: str, compute) -> dict:
    """``compute()`` -> {"f", "x", "grid_cost", "de_to_1pct"}, kept in the JSON file
    ``cache_path`` under ``key`` (the best known costs thousands of simulations a scenario)."""
    cache = json.loads(cache_path.read_text()) if cache_path and cache_path.exists() else {}
    if key not in cache:
        f, x, n, de = compute()
        cache = json.loads(cache_path.read_text()) if cache_path and cache_path.exists() else {}
        cache[key] = {"f": f, "x": list(x), "grid_cost": n, "de_to_1pct": de}
        if cache_path:
            cache_path.parent.mkdir(parents=True, exist_ok=True)
            cache_path.write_text(json.dumps(cache, indent=1, sort_keys=True))
    return cache[key]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", type=Path, default=DEFAULT_CONFIG)
    ap.add_argument("--scenarios", type=int, default=5)
    ap.add_argument(
        "--budget",
        type=int,
        default=None,
        help="the search's budget per scenario in simulated windows (default: the schema's)",
    )
    ap.add_argument("--seeds", type=int, default=1, help="runs of the default method each")
    ap.add_argument(
        "--doe-seed",
        type=int,
        default=None,
        help="plan --scenarios scenarios with this DOE seed instead of the config's plan",
    )
    ap.add_argument(
        "--cache",
        type=Path,
        default=Path("out/bench-reference-best.json"),
        help="JSON file that keeps each scenario's grid-and-DE optimum between runs",
    )
    ap.add_argument("--best-only", action="store_true", help="compute the best known only")
    ap.add_argument(
        "--cached-only", action="store_true", help="only the scenarios whose best is cached"
    )
    ap.add_argument(
        "--budget-in",
        choices=["runs", "windows"],
        default=None,
        help="what the search budget counts (default: the pipeline's choice)",
    )
    ap.add_argument(
        "--polish", type=int, default=None, help="simulations of a repair's (long) polish"
    )
    args = ap.parse_args()
    if args.polish is not None:
        crosscheck.POLISH_EVALUATIONS = args.polish
    if args.budget_in is not None:
        pipeline.BUDGET_IN_WINDOWS = args.budget_in == "windows"
    source: Path | dict = args.config
    if args.doe_seed is not None:  # (a config with relative paths: run it from its folder)
        source = json.loads(args.config.read_text())
        source.setdefault("doe", {}).update(n_scenarios=args.scenarios, seed=args.doe_seed)
    planned = pipeline.plan(source)
    raw = planned["config"]
    if args.budget is None:  # the schema's default, not the example's own (a quick one)
        reference = schema_rules.schema()["$defs"]["simulation"]["properties"]["reference"]
        args.budget = reference["properties"]["max_evaluations"]["default"]
    raw["simulation"]["reference"]["max_evaluations"] = args.budget
    cfg = load_config(raw, check_model=False)
    ref = cfg.simulation.reference
    bounds = {"kp": ref.kp, "ti": ref.ti, "td": ref.td}
    preps, best = {}, {}
    t0 = time.perf_counter()
    for s in planned["scenarios"][: args.scenarios]:
        prep = PreparedScenario(cfg, s["parameters"])
        if prep.infeasible:
            continue
        preps[s["index"]] = (s, prep)
        key = "|".join(
            [args.config.name, str(args.doe_seed), json.dumps(s["parameters"], sort_keys=True)]
        )
        if args.cached_only and key not in json.loads(args.cache.read_text()):
            continue
        best[s["index"]] = cached_best(
            args.cache,
            key,
            lambda prep=prep, s=s: strict_best(prep, cfg, bounds, s["index"]),
        )
    print(f"best known of {len(best)} scenarios: {time.perf_counter() - t0:.0f} s")
    if args.best_only:
        return
    report_runs(args, cfg, preps, best)


def searched(cfg, preps: dict, k: int) -> tuple[list[dict], dict]:
    """The default method on every scenario of ``preps`` with seed ``k``: the scenario results
    the cross-check reads (index KPI only) and the search results by index."""
    index = cfg.kpi.index
    results, runs = [], {}
    for i, (s, prep) in preps.items():
        run = pipeline.optimize_scenario(cfg, prep, seed_offset=i + 1000 * k)
        runs[i] = run
        tested = prep.index_value(cfg.pid())
        results.append(
            {
                "index": i,
                "parameters": s["parameters"],
                "status": "ok",
                "feasible": True,
                "start": {"u": prep.start.u},
                "tested": {"kpis": {index: tested}},
                "reference": {**run.to_dict(), "kpis": {index: run.fun}},
                "eta": analysis.eta(run.fun, tested),
            }
        )
    return results, runs


def cross_checked(cfg, preps: dict, results: list[dict]) -> tuple[list[dict], dict]:
    """The cross-check of ``results`` in this process: its scored values and what it cost
    {"runs", "windows" (scoring runs and the windows they simulated), "polish" (runs)}."""
    index = cfg.kpi.index
    by_key = {json.dumps(s["parameters"], sort_keys=True): prep for s, prep in preps.values()}
    cost = {"runs": 0, "windows": 0.0, "polish": 0}

    def evaluate(config_json, parameters_json, xs, u_start=None, limit=None):
        prep = by_key[parameters_json]
        out = [prep.index_value(cfg.reference_pid(*x), limit=limit) for x in xs]
        cost["runs"] += len(out)
        cost["windows"] += sum(getattr(v, "fraction", 1.0) for v in out)
        return out

    def polish(config_json, parameters_json, start, u_start=None, budget=None):
        new = crosscheck.polish_on(by_key[parameters_json], start, budget=budget)
        cost["polish"] += new["nfev"]
        return {**new, "kpis": {index: new["fun"]}}

    scored = crosscheck.cross_check(cfg, results, evaluate=evaluate, polish=polish)
    return scored, cost


def run_seed(cfg, preps: dict, k: int) -> list[dict]:
    """The default method on every scenario with seed ``k``, then the cross-check across them:
    per scenario {"index", "before", "after", "nfev", "cross_nfev", "beaten_by", "seen", ...}
    (before/after: the reference KPI without and with the cross-check; seen: every value the
    cross-check scored there)."""
    results, runs = searched(cfg, preps, k)
    scored, scoring = cross_checked(cfg, preps, results)
    seen: dict[int, list[float]] = {}
    for row in scored:
        if row["kpi"] is not None:
            seen.setdefault(row["target"], []).append(row["kpi"])
    return [
        {
            "index": r["index"],
            "before": runs[r["index"]].fun,
            "after": r["reference"]["fun"],
            "nfev": runs[r["index"]].nfev,
            "cross_nfev": r["reference"].get("cross_nfev", 0),
            "beaten_by": r["reference"].get("beaten_by"),
            "seen": seen.get(r["index"], []),
            # windows simulated by the search with abandonment (without it: one run per
            # distinct point, nfev less the step test)
            "windows": runs[r["index"]].windows,
            # the plant's step test: one run, two from an unsteady start (pipeline.identify_plant)
            "tests": 2 if preps[r["index"]][1].unsteady else 1,
            "scoring": scoring,
        }
        for r in results
    ]


def report_runs(args, cfg, preps: dict, best: dict) -> None:
    """Runs over ``args.seeds`` seeds, the best known made strict with everything they found,
    and the table of gaps before and after the cross-check."""
    per_seed = [run_seed(cfg, preps, k) for k in range(args.seeds)]
    f_best = {i: b["f"] for i, b in best.items()}
    for rows in per_seed:
        for r in rows:
            if r["index"] in f_best:
                f_best[r["index"]] = min([f_best[r["index"]], r["before"], r["after"], *r["seen"]])
    per_seed = [[r for r in rows if r["index"] in f_best] for rows in per_seed]
    print(
        f"config: {args.config}  budget: {args.budget} "
        f"{'windows' if pipeline.BUDGET_IN_WINDOWS else 'runs'}  runs per scenario: {args.seeds}"
    )
    print(
        f"{'scen':>4} {'best known':>12} {'grid':>6} {'DE ->1%':>8} {'gap before':>11} "
        f"{'gap after':>10} {'nfev':>5} {'cross':>5} {'beaten':>6}  best (Kp, Ti, Td)"
    )
    gaps = {"before": [], "after": []}
    for i, b in best.items():
        rows = [r for rs in per_seed for r in rs if r["index"] == i]
        g = {w: [r[w] / f_best[i] - 1 for r in rows] for w in gaps}
        for w in gaps:
            gaps[w] += g[w]
        x = b["x"]
        print(
            f"{i:>4} {f_best[i]:>12.5g} {b['grid_cost']:>6} {str(b['de_to_1pct']):>8} "
            f"{100 * max(g['before']):>10.2f}% {100 * max(g['after']):>9.2f}% "
            f"{max(r['nfev'] for r in rows):>5} {max(r['cross_nfev'] for r in rows):>5} "
            f"{sum(r['beaten_by'] is not None for r in rows):>6}  "
            f"({x[0]:.3g}, {x[1]:.3g}, {x[2]:.3g})"
        )
    flat = [r for rs in per_seed for r in rs]
    search = float(np.mean([r["nfev"] for r in flat]))
    cross = float(np.mean([r["cross_nfev"] for r in flat]))
    for w, label in (("before", "search alone"), ("after", "with the cross-check")):
        gs = gaps[w]
        print(
            f"{label:>21}: within 1 % {sum(v <= 0.01 for v in gs)}/{len(gs)} runs, beyond 5 % "
            f"{sum(v > 0.05 for v in gs)}; worst {100 * max(gs):.2f} %, median "
            f"{100 * float(np.median(gs)):.2f} %"
        )
    print(
        f"points simulated per scenario run (whole or abandoned), mean: search {search:.1f}, "
        f"cross-check {cross:.1f}, "
        f"together {search + cross:.1f}"
    )
    window = cfg.simulation.time - cfg.simulation.initialization_time
    done = sum(r["windows"] for r in flat)
    full = sum(r["nfev"] - r["tests"] for r in flat)
    scoring = {id(r["scoring"]): r["scoring"] for r in flat}.values()
    s_runs = sum(v["runs"] for v in scoring)
    s_done = sum(v["windows"] for v in scoring)
    repairs = sum(v["polish"] for v in scoring)
    n_runs = len(flat)
    search_w = (done + sum(r["tests"] for r in flat)) / n_runs
    print(
        f"simulated windows per scenario run (an abandoned run counts its share), mean: search "
        f"{search_w:.1f} (the budget: {args.budget}, step test included), cross-check scoring "
        f"{s_done / n_runs:.1f}, together {search_w + s_done / n_runs:.1f}; repairs "
        f"{repairs / n_runs:.1f} runs more"
    )
    print(
        f"early abandonment, search: {done * window:.4g} simulated s instead of "
        f"{full * window:.4g} (saved {(full - done) * window:.4g} s, {100 * (1 - done / full):.1f} "
        f"%); cross-check scoring: {s_done * window:.4g} s instead of {s_runs * window:.4g} "
        f"(saved {100 * (1 - s_done / max(s_runs, 1)):.1f} %)"
    )


if __name__ == "__main__":
    main()
