"""The robust search of the suggestion: the max-min choice of one parameter set over the
scenarios under the constraints, then the spread among the sets that attain it.

The objective needs one simulation per scenario per parameter set, is not smooth (a minimum
over scenarios, constraints that switch on), and has no gradient. So the search starts from
sets that are good somewhere (``candidate_sets``), all scored in one pass over the scenarios;
then a bounded Nelder-Mead search runs from the best of them on the penalised objective

    f(x) = 1 - min_i eta_i(x)          if x meets every constraint on every scenario,
    f(x) = 1 + sum of the excesses     otherwise (each excess relative to its limit),

so any set that meets the constraints beats any that does not, and among those the larger
worst-case eta wins. Its worst case may be flat: a scenario whose KPI no set near the start
changes (a loop that starts saturated in a dead zone of its actuator and stays there over the
window whatever the gains) ties every set on it, and the max-min alone keeps its first start.
So the max-min's search ends once ``STALL`` sets tie with its best since it last rose, and the
rest of the budget goes to the spread, a second search from the best of every set scored so
far on

    g(x) = f(x)                                   if x breaks a constraint,
    g(x) = 1 + (w* - min_i eta_i(x)) / w*         if its worst-case eta is below w*,
    g(x) = 1 - (prod_i eta_i(x))^(1/n)            otherwise,

w* the max-min's worst-case eta: among the sets that meet the constraints and keep the worst
case at w*, the largest geometric mean of eta wins (the mean of log KPI_opt,i / KPI_i(x), which
weighs each scenario's relative gain alike, as the mean improvement over the tested controller
does). The chosen set's worst-case eta is never below the max-min's.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from assessment.advice.analysis import eta_of
from assessment.advice.checks import Constraints, Gains, excess
from assessment.advice.margin_checks import margin_excess
from assessment.reference import search as reference
from assessment.reference import tuning

#: Nelder-Mead evaluations of the robust search; each simulates every feasible scenario.
ROBUST_EVALUATIONS = 40

#: Sets that tie with the best worst-case eta (within ``STALL_GAIN`` of it) since it last
#: rose by more, after which the max-min's search ends, leaving the rest of its budget to
#: the spread (module docstring): on a flat worst case it ends at once.
STALL = 10
STALL_GAIN = 1e-3

#: Points per axis of the PI grid among the robust search's starting sets (inside the bounds).
GRID_POINTS = 6

# --------------------------------------------------------------------------- the max-min choice


def penalised(
    rows: Mapping[int, Mapping[str, Any] | None],
    kpi_opt: Mapping[int, float],
    cons: Constraints,
    extra_excess: float = 0.0,
    holdout_cons: Constraints | None = None,
) -> float:
    """The robust search's objective f (module docstring): eta over the scenarios of
    ``kpi_opt``, ``cons`` on their runs; the other runs of ``rows`` are operating points that
    only constrain, with ``holdout_cons`` (default ``cons``)."""
    full = cons if holdout_cons is None else holdout_cons
    total = extra_excess + sum(excess(rows[i], cons if i in kpi_opt else full) for i in rows)
    if total > 0:
        return 1.0 + total
    return 1.0 - min((eta_of(rows.get(i), kpi_opt[i]) for i in kpi_opt), default=1.0)


def spread(
    rows: Mapping[int, Mapping[str, Any] | None],
    kpi_opt: Mapping[int, float],
    cons: Constraints,
    floor: float,
    extra_excess: float = 0.0,
    holdout_cons: Constraints | None = None,
) -> float:
    """The second stage's objective g (module docstring): ``penalised``'s penalty for a set
    that breaks a constraint; for one that meets them, 1 plus its shortfall (relative) when
    its worst-case eta is below ``floor``, else 1 minus the geometric mean of its etas."""
    f = penalised(rows, kpi_opt, cons, extra_excess, holdout_cons)
    if f > 1.0:
        return f
    etas = [eta_of(rows.get(i), kpi_opt[i]) for i in kpi_opt]
    worst = min(etas, default=1.0)
    if worst < floor:
        return 1.0 + (floor - worst) / max(floor, 1e-300)
    return 1.0 - float(np.exp(np.mean(np.log(np.maximum(etas, 1e-300))))) if etas else 0.0


def robust_choice(
    evaluate: Callable[[Sequence[Gains]], list[dict[int, dict]]],
    candidates: Sequence[Gains],
    kpi_opt: Mapping[int, float],
    cons: Constraints,
    *,
    bounds: Mapping[str, Sequence[float]],
    margin_of: Callable[[Gains], dict[str, Any]] | None = None,
    evaluations: int = ROBUST_EVALUATIONS,
    td_tolerance: float = 0.0,
    seed: int = 0,
    holdout_cons: Constraints | None = None,
    scored: Callable[[Sequence[Gains]], list[dict[int, dict]]] | None = None,
) -> dict[str, Any]:
    """The max-min choice over the scenarios of ``kpi_opt`` (index -> KPI_opt), then the
    spread (module docstring): ``evaluations`` sets at most over both stages' searches.

    ``evaluate(xs)`` gives, for each set in ``xs``, its check rows (scenario index -> row of
    ``trajectory_checks``) over those scenarios and any operating points that only constrain
    (``holdout_cons``); ``margin_of(x)`` the margin summary of a set when margins are
    constraints. ``scored(xs)``: the rows over the scenarios of ``kpi_opt`` alone, when those
    cost less (a refinement has them already): f over them is a lower bound of f (the other
    points only add excess), so the starting sets run on the other points in the order of
    that bound, a batch of ``LAZY_BATCH`` at a time, until none left can beat the best (the
    same start as scoring all of them: ties go to the first). Returns {"x", "objective" (f of
    the set), "worst_eta", "max_min_eta" (the first stage's), "feasible" (meets every
    constraint), "source", "td_dropped", "evaluated": [(x, rows)] every set scored}.
    """
    seen: dict[Gains, dict[int, dict]] = {}

    def extra(x: Gains) -> float:
        return margin_excess(margin_of(x), cons) if margin_of and cons.uses_margins else 0.0

    def rows_of(xs: Sequence[Gains]) -> list[dict[int, dict]]:
        todo = list(dict.fromkeys(x for x in xs if x not in seen))
        for x, rows in zip(todo, evaluate(todo) if todo else [], strict=True):
            seen[x] = rows
        return [seen[x] for x in xs]

    def f(x: Gains) -> float:
        return penalised(rows_of([x])[0], kpi_opt, cons, extra(x), holdout_cons)

    def worst_eta(x: Gains) -> float:
        return min((eta_of(rows_of([x])[0].get(i), kpi_opt[i]) for i in kpi_opt), default=1.0)

    candidates = [tuple(float(v) for v in x) for x in candidates]
    if scored is None:
        rows_of(candidates)
        first = None
    else:
        bound = [
            penalised(r, kpi_opt, cons, extra(x), holdout_cons)
            for x, r in zip(candidates, scored(candidates), strict=True)
        ]
        first = _lazy_best(candidates, bound, lambda xs: [f(x) for x in _ran(rows_of, xs)])
    best_x, source, spent = _searched(
        f, candidates, evaluations, bounds, seed, stall=STALL, first=first
    )
    max_min = worst_eta(best_x) if f(best_x) <= 1.0 else None
    objective = f
    if max_min is not None:

        def objective(x: Gains) -> float:
            return spread(rows_of([x])[0], kpi_opt, cons, max_min, extra(x), holdout_cons)

        # Every set scored so far is a start: the best of them by the spread begins.
        spread_x, spread_source, _ = _searched(
            objective, list(seen), evaluations - spent, bounds, seed
        )
        if objective(spread_x) < objective(best_x):
            best_x, source = spread_x, f"{spread_source}, the spread"
    best_x, td_dropped = _without_td(objective, best_x, td_tolerance)
    best_f = f(best_x)
    return {
        "x": best_x,
        "objective": best_f,
        "worst_eta": worst_eta(best_x) if best_f <= 1.0 else None,
        "max_min_eta": max_min,
        "feasible": best_f <= 1.0,
        "source": source,
        "td_dropped": td_dropped,
        "evaluated": list(seen.items()),
    }


def _without_td(objective: Callable[[Gains], float], x: Gains, tolerance: float):
    """(x with Td 0 where that meets the constraints and its score 1 - objective falls by less
    than ``tolerance``, else x; whether Td was dropped)."""
    g = objective(x)
    if x[2] > 0 and g <= 1.0:
        no_td = (x[0], x[1], 0.0)
        g0 = objective(no_td)
        if g0 <= 1.0 and (1.0 - g0) >= (1.0 - g) * (1.0 - tolerance):
            return no_td, True
    return x, False


def _ran(rows_of: Callable, xs: Sequence[Gains]) -> Sequence[Gains]:
    """``xs``, once ``rows_of`` has run them in one batch."""
    rows_of(xs)
    return xs


#: Starting sets a batch when they run on a refinement's points in the order of their bound.
LAZY_BATCH = 4


def _lazy_best(
    candidates: Sequence[Gains], bound: Sequence[float], values: Callable[[Sequence], list]
) -> int:
    """The index of the best of ``candidates`` by f, the first of equals, where ``bound[k]``
    is a lower bound of candidate k's f and ``values(xs)`` gives f of each (one batch): the
    candidates in the order of (bound, index), a batch at a time, until the next can neither
    beat the best nor tie with it from an earlier place."""
    order = sorted(range(len(candidates)), key=lambda k: (bound[k], k))
    best: tuple[float, int] | None = None
    for lo in range(0, len(order), LAZY_BATCH):
        ks = [k for k in order[lo : lo + LAZY_BATCH] if best is None or (bound[k], k) < best]
        if not ks:
            break
        for k, value in zip(ks, values([candidates[k] for k in ks]), strict=True):
            if best is None or (value, k) < best:
                best = (value, k)
    return 0 if best is None else best[1]


class _Stalled(Exception):
    """A search that went ``STALL`` sets without a better one."""


def _searched(
    objective: Callable[[Gains], float],
    starts: Sequence[Gains],
    evaluations: int,
    bounds: Mapping[str, Sequence[float]],
    seed: int,
    *,
    stall: int | None = None,
    first: int | None = None,
) -> tuple[Gains, str, int]:
    """The best of ``starts`` by ``objective`` (the first of equals), then a bounded
    Nelder-Mead search of at most ``evaluations`` sets from it, ended early once ``stall``
    sets tie with the best (their score 1 - objective within ``STALL_GAIN`` of its) since it
    last rose by more: (the best set, where it came from, the sets it searched). ``first``:
    the index of the best start where it is known."""
    if first is None:
        best_f, k = min((objective(x), k) for k, x in enumerate(starts))
    else:  # the best start is known
        best_f, k = objective(starts[first]), first
    best = {"x": starts[k], "f": best_f, "source": f"candidate {k}", "calls": 0, "since": 0}
    if evaluations <= 0:
        return best["x"], best["source"], 0

    def searched(kp: float, ti: float, td: float) -> float:
        x = (float(kp), float(ti), float(td))
        value = objective(x)
        best["calls"] += 1
        gain, tie = best["f"] - value, STALL_GAIN * abs(1.0 - best["f"])
        if gain > tie:
            best["since"] = 0
        elif gain >= -tie:  # as good as the best: the surface is flat here
            best["since"] += 1
        if value < best["f"]:
            best.update(x=x, f=value, source=f"candidate {k}, Nelder-Mead")
        if stall is not None and best["since"] >= stall:
            raise _Stalled
        return value

    with contextlib.suppress(_Stalled):
        reference.optimize_reference(
            searched,
            bounds=dict(bounds),
            method="nelder-mead",
            max_evaluations=evaluations,
            seed=seed,
            hints=[best["x"]],
        )
    return best["x"], best["source"], best["calls"]


def candidate_sets(
    center: Gains,
    optima: Sequence[Gains],
    models: Sequence[dict | None],
    bounds: Mapping[str, Sequence[float]],
    *,
    tested: Gains | None = None,
    grid: int = GRID_POINTS,
) -> list[Gains]:
    """The starting sets of the robust search, clipped into the bounds: the cluster centre,
    the given optima, the tested controller, the tuning rules' gains of the median identified
    plant model, SIMC PIs with the closed-loop time constant at 1 and 3 times the model's time
    constant (slow and safe), and a ``grid`` x ``grid`` PI grid, logarithmic in Kp and Ti over
    the bounds (the constrained optimum is seldom near an unconstrained one)."""
    out = [center, *optima] + ([tested] if tested is not None else [])
    usable = [m for m in models if m and m.get("gain")]
    if usable:
        median = tuning.FopdtModel(
            gain=float(np.median([abs(m["gain"]) for m in usable])),
            time_constant=float(np.median([m["time_constant"] for m in usable])),
            dead_time=float(np.median([m["dead_time"] for m in usable])),
        )
        out += list(tuning.rule_gains(median).values())
        k, t, dead = median.gain, median.time_constant, median.dead_time
        for factor in (1.0, 3.0):
            lam = factor * t
            out.append((t / (k * (lam + dead)), min(t, 4.0 * (lam + dead)), 0.0))
    (kp_lo, kp_hi), (ti_lo, ti_hi) = bounds["kp"], bounds["ti"]
    for kp in np.geomspace(kp_lo, kp_hi, grid + 2)[1:-1]:
        for ti in np.geomspace(ti_lo, ti_hi, grid + 2)[1:-1]:
            out.append((float(kp), float(ti), float(bounds["td"][0])))
    return list(dict.fromkeys(clip(x, bounds) for x in out))


def clip(x: Sequence[float | None], bounds: Mapping[str, Sequence[float]]) -> Gains:
    """(kp, ti, td) inside the bounds (a missing Ti becomes the upper bound of Ti)."""
    values = []
    for name, v in zip(("kp", "ti", "td"), x, strict=True):
        lo, hi = (float(b) for b in bounds[name])
        v = hi if v is None else float(v)
        values.append(min(max(v, lo), hi))
    return values[0], values[1], values[2]
