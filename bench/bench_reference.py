"""Reference optimisation: simulations needed to come within 1 % of the best known optimum.

The best known optimum of each scenario is the best of: a dense log-spaced grid over Kp, Ti, Td
followed by Nelder-Mead polishes from the best grid points (no budget), differential evolution
run to convergence, and the default method. Against it: the default
method (auto) at its budget, and scipy's differential evolution with default settings.
Prints a table; run `python bench/bench_reference.py [CONFIG.json] [--scenarios N]`.
"""

from __future__ import annotations

import argparse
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
    ap.add_argument(
        "--budget", type=int, default=None, help="default: the config's max_evaluations"
    )
    args = ap.parse_args()
    planned = pipeline.plan(args.config)
    cfg = load_config(planned["config"], check_model=False)
    ref = cfg.simulation.reference
    bounds = {"kp": ref.kp, "ti": ref.ti, "td": ref.td}
    rows = []
    for s in planned["scenarios"][: args.scenarios]:
        prep = PreparedScenario(cfg, s["parameters"])

        def objective(kp, ti, td, trace=None, prep=prep):
            v = prep.index_value(cfg.reference_pid(kp, ti, td))
            if trace is not None:
                trace.append(v)
            return v

        t0 = time.perf_counter()
        f_best, x_best, n_best = best_known(objective, bounds)
        t_best = time.perf_counter() - t0
        trace_auto: list[float] = []
        res = optimize_reference(
            lambda *x, tr=trace_auto: objective(*x, trace=tr),
            bounds=bounds,
            max_evaluations=args.budget or ref.max_evaluations,
            seed=ref.seed + s["index"],
            hints=[(cfg.pid().kp, cfg.pid().ti, cfg.pid().td)],
        )
        trace_de: list[float] = []
        de = optimize_reference(
            lambda *x, tr=trace_de: objective(*x, trace=tr),
            bounds=bounds,
            method="differential-evolution",
            max_evaluations=20000,
            seed=s["index"],
        )
        # The landscape can hold several basins: the best known is the best any method found.
        for f, x in ((res.fun, res.x), (de.fun, de.x)):
            if f < f_best:
                f_best, x_best = f, x
        target = f_best * 1.01
        rows.append(
            (
                s["index"],
                f_best,
                n_best,
                t_best,
                res.fun / f_best - 1,
                res.nfev,
                evaluations_to_within(trace_auto, target),
                evaluations_to_within(trace_de, target),
                len(trace_de),
                x_best,
                res.x,
            )
        )
    print(f"config: {args.config}")
    print(
        f"{'scen':>4} {'best known':>12} {'cost':>6} {'auto gap':>9} {'auto nfev':>9} "
        f"{'auto ->1%':>9} {'DE ->1%':>8} {'DE nfev':>8}  best (Kp, Ti, Td) / auto"
    )
    for r in rows:
        print(
            f"{r[0]:>4} {r[1]:>12.5g} {r[2]:>6} {100 * r[4]:>8.2f}% {r[5]:>9} {str(r[6]):>9} "
            f"{str(r[7]):>8} {r[8]:>8}  ({r[9][0]:.3g}, {r[9][1]:.3g}, {r[9][2]:.3g}) / "
            f"({r[10][0]:.3g}, {r[10][1]:.3g}, {r[10][2]:.3g})"
        )


if __name__ == "__main__":
    main()
