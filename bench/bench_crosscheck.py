"""The cost of the cross-check of the references against the number of scenarios.

Plans N scenarios of a config (the FOPDT example by default, the DOE's size set to N), runs
each reference search (``--budget`` simulations; a small budget leaves more references for the
cross-check to repair, so its polishes cost more than at the default), then times the
cross-check in one process and counts its simulations: the scoring runs (at most the shared
sources plus k neighbours per scenario; early abandonment stops most of them, so the windows
they simulate are given too) and the polishes of the references it replaced. Run
`python bench/bench_crosscheck.py [CONFIG.json] [--scenarios 20 200 2000] [--budget 150]`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_reference import cross_checked, searched  # noqa: E402

from assessment import pipeline  # noqa: E402
from assessment.config.loading import load_config  # noqa: E402
from assessment.loop.scenario import PreparedScenario  # noqa: E402

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "examples" / "fopdt.json"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", type=Path, default=DEFAULT_CONFIG)
    ap.add_argument("--scenarios", type=int, nargs="+", default=[20, 200, 2000])
    ap.add_argument("--budget", type=int, default=150, help="simulations of each reference")
    args = ap.parse_args()
    print(f"config: {args.config}  reference budget: {args.budget}")
    print(
        f"{'N':>6} {'search s':>9} {'scoring runs':>12} {'per scen':>8} {'windows':>9} "
        f"{'replaced':>8} {'polish runs':>11} {'all runs':>9} {'per scen':>8} {'wall s':>7} "
        f"{'ms/run':>7}"
    )
    for n in args.scenarios:
        source = json.loads(args.config.read_text())
        source.setdefault("doe", {})["n_scenarios"] = n
        planned = pipeline.plan(source)
        raw = planned["config"]
        raw["simulation"]["reference"]["max_evaluations"] = args.budget
        cfg = load_config(raw, check_model=False)
        t0 = time.perf_counter()
        preps = {}
        for s in planned["scenarios"]:
            prep = PreparedScenario(cfg, s["parameters"])
            if not prep.infeasible:
                preps[s["index"]] = (s, prep)
        results, _ = searched(cfg, preps, 0)
        t_search = time.perf_counter() - t0
        t0 = time.perf_counter()
        _, cost = cross_checked(cfg, preps, results)
        wall = time.perf_counter() - t0
        replaced = sum("search" in r["reference"] for r in results)
        total = cost["runs"] + cost["polish"]
        m = len(results)
        print(
            f"{m:>6} {t_search:>9.1f} {cost['runs']:>12} {cost['runs'] / m:>8.1f} "
            f"{cost['windows']:>9.1f} {replaced:>8} {cost['polish']:>11} {total:>9} "
            f"{total / m:>8.1f} {wall:>7.1f} {1000 * wall / max(total, 1):>7.2f}"
        )


if __name__ == "__main__":
    main()
