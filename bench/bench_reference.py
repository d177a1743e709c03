"""Reference optimisation: simulations needed to come within 1 % of the best known optimum.

The best known optimum of each scenario is the best of: a dense log-spaced grid over Kp, Ti, Td
followed by Nelder-Mead polishes from the best grid points (no budget), differential evolution
run to convergence, and the default method. Against it: the default
method (auto, as the pipeline runs it: one step test of the plant, tuning-rule starts, the search)
at its budget, over ``--seeds`` seeds, and scipy's differential evolution with default settings.
Prints a table; run
`python bench/bench_reference.py [CONFIG.json] [--scenarios N] [--budget 150] [--seeds K]`.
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
from assessment.config import load_config  # noqa: E402
from assessment.reference import optimize_reference  # noqa: E402
from assessment.scenario import PreparedScenario  # noqa: E402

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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", type=Path, default=DEFAULT_CONFIG)
    ap.add_argument("--scenarios", type=int, default=5)
    ap.add_argument("--budget", type=int, default=150, help="simulations per scenario")
    ap.add_argument("--seeds", type=int, default=1, help="runs of the default method each")
    ap.add_argument(
        "--doe-seed",
        type=int,
        default=None,
        help="plan --scenarios scenarios with this DOE seed instead of the config's plan",
    )
    args = ap.parse_args()
    source: Path | dict = args.config
    if args.doe_seed is not None:  # (a config with relative paths: run it from its folder)
        source = json.loads(args.config.read_text())
        source.setdefault("doe", {}).update(n_scenarios=args.scenarios, seed=args.doe_seed)
    planned = pipeline.plan(source)
    raw = planned["config"]
    raw["simulation"]["reference"]["max_evaluations"] = args.budget
    cfg = load_config(raw, check_model=False)
    ref = cfg.simulation.reference
    bounds = {"kp": ref.kp, "ti": ref.ti, "td": ref.td}
    rows, gaps = [], []
    for s in planned["scenarios"][: args.scenarios]:
        prep = PreparedScenario(cfg, s["parameters"])
        if prep.infeasible:
            continue

        def objective(kp, ti, td, trace=None, prep=prep):
            v = prep.index_value(cfg.reference_pid(kp, ti, td))
            if trace is not None:
                trace.append(v)
            return v

        t0 = time.perf_counter()
        f_best, x_best, n_best = best_known(objective, bounds)
        t_best = time.perf_counter() - t0
        # the default method as the pipeline runs it: step test, tuning-rule starts, search
        runs = [
            pipeline.optimize_scenario(cfg, prep, seed_offset=s["index"] + 1000 * k)
            for k in range(args.seeds)
        ]
        trace_de: list[float] = []
        de = optimize_reference(
            lambda *x, tr=trace_de: objective(*x, trace=tr),
            bounds=bounds,
            method="differential-evolution",
            max_evaluations=20000,
            seed=s["index"],
        )
        # The landscape can hold several basins: the best known is the best any method found.
        for f, x in [(r.fun, r.x) for r in runs] + [(de.fun, de.x)]:
            if f < f_best:
                f_best, x_best = f, x
        run_gaps = [r.fun / f_best - 1 for r in runs]
        gaps += run_gaps
        rows.append(
            (
                s["index"],
                f_best,
                n_best,
                t_best,
                max(run_gaps),
                max(r.nfev for r in runs),
                evaluations_to_within(trace_de, f_best * 1.01),
                len(trace_de),
                x_best,
                runs[0].x,
            )
        )
    print(f"config: {args.config}  budget: {args.budget}  runs per scenario: {args.seeds}")
    print(
        f"{'scen':>4} {'best known':>12} {'cost':>6} {'auto gap':>9} {'auto nfev':>9} "
        f"{'DE ->1%':>8} {'DE nfev':>8}  best (Kp, Ti, Td) / auto"
    )
    for r in rows:
        print(
            f"{r[0]:>4} {r[1]:>12.5g} {r[2]:>6} {100 * r[4]:>8.2f}% {r[5]:>9} "
            f"{str(r[6]):>8} {r[7]:>8}  ({r[8][0]:.3g}, {r[8][1]:.3g}, {r[8][2]:.3g}) / "
            f"({r[9][0]:.3g}, {r[9][1]:.3g}, {r[9][2]:.3g})"
        )
    if gaps:
        hits = sum(g <= 0.01 for g in gaps)
        print(
            f"auto within 1 % of the best known: {hits}/{len(gaps)} runs; worst gap "
            f"{100 * max(gaps):.2f} %, median {100 * float(np.median(gaps)):.2f} %"
        )


if __name__ == "__main__":
    main()
