"""The falsification search: operating points where a chosen parameter set breaks a constraint.

The holdout samples the envelope; this searches it. A seeded differential evolution
(``scipy.optimize.differential_evolution``, deferred updating, so each generation is one batch
over the workers) maximises, over the holdout's setpoint operating points (the DOE's ranges and
the held inputs, the holdout's longer window), the largest relative excess of the set's run
over the limits of ``suggestion.constraints``:

    score(p) = max_c (value_c(p) - limit_c) / max(limit_c, 1)

for c in overshoot (% of the step; only where it is at least ``overshoot_floor`` in the unit of
y), actuator reversals per hour, and the oscillation detector's half-cycle amplitude (unit of
y, where the run oscillates); a run that fails or diverges scores 1. A point the plant cannot
hold scores -1 (no controller is judged there). The budget ``suggestion.falsification
.evaluations`` (default 200) is the number of runs; population and generations follow from it.

Every run is kept: the worst point of each constraint over the search is reported, and those
that break their limit are the search's violations, which the suggestion's refinement takes
as constraints like a failed holdout point. The search stops at the end of the first
generation in which a run breaks a limit: one violation settles the verdict (the set is
refined, or not recommended with that point), so the rest of the budget would only look for
a worse one. A set that breaks nothing has always had the whole budget.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from assessment.advice import checks, holdout
from assessment.advice.progress import stage
from assessment.config.loading import Config, load_config
from assessment.loop.scenario import design_parameters

#: Runs of the search when the config names none.
EVALUATIONS = 200

#: The population of one generation, per dimension of the search (at least ``MIN_POPULATION``).
POPULATION_PER_DIMENSION = 5
MIN_POPULATION = 15

CONSTRAINTS = ("overshoot", "reversals_per_hour", "oscillation", "run")

#: A relative excess above this breaks a limit (as ``_worst`` says "violated").
VIOLATED = 1e-9


class _Broken(Exception):
    """A generation in which a run broke a limit: the search ends."""


def falsification_settings(cfg: Config) -> dict[str, int]:
    """``suggestion.falsification`` with the defaults filled: evaluations, seed."""
    f = dict((cfg.data.get("suggestion") or {}).get("falsification") or {})
    return {
        "evaluations": int(f.get("evaluations", EVALUATIONS)),
        "seed": cfg.doe.seed + 2 if f.get("seed") is None else int(f["seed"]),
    }


def excesses(row: Mapping[str, Any], cons: checks.Constraints) -> dict[str, tuple[float, float]]:
    """Each constraint's (value, limit) on one run; only those that apply to it. An overshoot
    below ``overshoot_floor`` in the unit of y passes whatever its percentage: its value here
    is scaled down by its share of the floor, so the search climbs towards larger steps."""
    if row.get("failed") or not math.isfinite(row.get("kpi") or math.inf):
        return {"run": (1.0, 0.0)}
    out = {}
    over = row.get("overshoot")
    if cons.max_overshoot is not None and over is not None:
        size = row.get("overshoot_abs") or 0.0
        if size < cons.overshoot_floor:
            over = min(over, cons.max_overshoot) * size / cons.overshoot_floor
        out["overshoot"] = (over, cons.max_overshoot)
    if cons.max_reversals_per_hour is not None and row.get("reversals_per_hour") is not None:
        out["reversals_per_hour"] = (row["reversals_per_hour"], cons.max_reversals_per_hour)
    if cons.check_oscillation:
        amp = float(row.get("oscillation_amplitude") or 0.0) if row.get("oscillating") else 0.0
        out["oscillation"] = (amp, cons.amplitude)
    return out


def score(pairs: Mapping[str, tuple[float, float]]) -> float:
    """The largest relative excess of (value, limit) pairs (module docstring)."""
    return max(
        ((v - lim) / max(abs(lim), 1.0) for v, lim in pairs.values()),
        default=-1.0,
    )


def falsify(
    cfg: Config,
    x: checks.Gains,
    *,
    map_fn: Callable | None = None,
    progress: Callable[[int, int], None] | None = None,
    starts: Sequence[Mapping[str, float]] = (),
) -> dict[str, Any]:
    """The search for the set ``x``: {"evaluations" (runs), "n_infeasible", "budget", "seed",
    "worst": [{"constraint", "parameters", "value", "limit", "violated"}] (one per constraint
    that applies, worst first), "violations": those of "worst" that break their limit}.
    ``progress(done, budget)`` after each generation; ``starts``: operating points (the
    holdout's worst for this set) that join the first generation, up to half of it."""
    settings = falsification_settings(cfg)
    budget = settings["evaluations"]
    empty = {"evaluations": 0, "n_infeasible": 0, "budget": budget, "seed": settings["seed"]}
    if budget <= 0:
        return empty | {"worst": [], "violations": []}
    text = holdout.config_texts(cfg)["setpoint"]
    dims = design_parameters(load_config(json.loads(text), check_model=False))
    dims = [p for p in dims if p.hi > p.lo]
    if not dims:
        return empty | {"worst": [], "violations": []}
    cons = checks.Constraints.of(cfg)
    mapper = map_fn or map
    seen: list[tuple[dict[str, float], dict[str, tuple[float, float]] | None]] = []

    def batch(population: np.ndarray) -> np.ndarray:
        """Scores of a generation (columns of ``population``), to minimise (negated)."""
        todo = min(population.shape[1], budget - len(seen))
        params = [
            {p.name: float(population[j, s]) for j, p in enumerate(dims)} for s in range(todo)
        ]
        rows = mapper(
            checks.evaluate_point,
            [text] * todo,
            [json.dumps(p, sort_keys=True) for p in params],
            [[list(x)]] * todo,
            [None] * todo,
        )
        out = np.full(population.shape[1], 2.0)  # past the budget: never the best
        for s, (p, r) in enumerate(zip(params, rows, strict=True)):
            row = r[0]
            pairs = None if row.get("feasible") is False else excesses(row, cons)
            seen.append((p, pairs))
            out[s] = 1.0 if pairs is None else -score(pairs)
        if progress is not None:
            progress(len(seen), budget)
        if np.any(out[:todo] < -VIOLATED):
            raise _Broken  # the end of the first generation that breaks a limit
        return out

    n_pop = max(MIN_POPULATION, POPULATION_PER_DIMENSION * len(dims))
    n_pop = max(5, min(n_pop, budget))  # differential evolution needs 5
    with stage(map_fn, "falsification", budget), contextlib.suppress(_Broken):
        _search(batch, dims, n_pop, budget, settings["seed"], starts)
    worst = _worst(seen)
    return {
        "evaluations": len(seen),
        "n_infeasible": sum(pairs is None for _, pairs in seen),
        "budget": budget,
        "seed": settings["seed"],
        "worst": worst,
        "violations": [w for w in worst if w["violated"]],
    }


def _search(batch, dims, n_pop: int, budget: int, seed: int, starts) -> None:
    """Differential evolution over the dimensions, its generations scored by ``batch``."""
    # scipy is imported when the search runs: the command line and the assessment start
    # without it (tests/assessment/test_boundary.py), and only the summary needs it.
    from scipy.optimize import differential_evolution

    generations = max(0, math.ceil(budget / n_pop) - 1)
    differential_evolution(
        batch,
        [(p.lo, p.hi) for p in dims],
        popsize=1,  # the population is given by ``init``
        init=_initial(dims, n_pop, seed, starts),
        maxiter=generations,
        tol=0.0,
        atol=0.0,
        polish=False,
        seed=seed,
        vectorized=True,
        updating="deferred",
    )


def _initial(
    dims: Sequence, n: int, seed: int, starts: Sequence[Mapping[str, float]] = ()
) -> np.ndarray:
    """The first generation: ``starts`` that name every dimension (at most half of ``n``,
    clipped into the bounds), the rest a Latin hypercube over the dimensions."""
    from scipy.stats import qmc  # when the search runs, as in _search

    lo = np.array([p.lo for p in dims])
    hi = np.array([p.hi for p in dims])
    given = [
        np.clip([float(s[p.name]) for p in dims], lo, hi)
        for s in starts
        if all(p.name in s for p in dims)
    ][: n // 2]
    unit = qmc.LatinHypercube(d=len(dims), seed=seed).random(n - len(given))
    rows = [*given, *(lo + unit * (hi - lo))]
    return np.array(rows, dtype=float)


def _worst(seen: Sequence[tuple[dict, dict | None]]) -> list[dict[str, Any]]:
    """The worst point of each constraint over the runs, the largest relative excess first."""
    best: dict[str, tuple[float, dict, float, float]] = {}
    for params, pairs in seen:
        for name, (value, limit) in (pairs or {}).items():
            rel = (value - limit) / max(abs(limit), 1.0)
            if name not in best or rel > best[name][0]:
                best[name] = (rel, params, value, limit)
    rows = [
        {
            "constraint": name,
            "parameters": params,
            "value": value,
            "limit": limit,
            "violated": rel > VIOLATED,
        }
        for name, (rel, params, value, limit) in best.items()
    ]
    return sorted(rows, key=lambda r: -(r["value"] - r["limit"]) / max(abs(r["limit"]), 1.0))
