"""The cross-check of the references: is each scenario's optimum the best parameter set known?

A reference search spends a fixed budget on one scenario and can end in a basin that another
scenario's optimum beats (the KPI landscapes of neighbouring operating points are alike). The
cross-check scores other scenarios' optima on each scenario:

- the *shared* sources, the same optima the suggestion scores on every scenario: the worst
  cases' and, spread evenly by eta, other scenarios' (:func:`candidate_sources`,
  ``MAX_SHARED`` at most);
- the optima of the scenario's ``k`` nearest neighbours in the scenario-parameter space,
  each parameter normalised to the span of the design (so a temperature in K and a flow in
  kg/s weigh alike).

So each scenario costs at most ``MAX_SHARED + k`` simulations and the whole check is linear in
the number of scenarios. Where an optimum of another scenario beats a scenario's own reference,
a Nelder-Mead polish starts from it on that scenario (``POLISH_EVALUATIONS`` simulations, or
``SHORT_POLISH_EVALUATIONS`` where it beat the reference by less than ``LARGE_GAIN``), and
the better of the two replaces the reference, and so the scenario's eta.

Each checked scenario's reference gets ``cross_checked`` (true), ``beaten_by`` (the index of
the scenario whose optimum beat it, or None) and ``cross_nfev`` (simulations the check spent on
it); a replaced reference keeps its search's result under ``search``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, MutableMapping, Sequence
from typing import Any

import numpy as np

from assessment.advice import analysis
from assessment.advice.kpi import Partial
from assessment.reference import search as reference

#: Shared sources scored on every scenario: the suggestion's candidates less its cluster centre
#: (scoring all optima on all scenarios would be quadratic).
MAX_SHARED = 11
#: Nearest neighbours whose optima are scored on a scenario.
NEIGHBOURS = 4
#: Simulations of the polish from an optimum that beat a reference by ``LARGE_GAIN`` or more
#: (another basin: the valve loop's repairs need about this many), and below it (the same
#: basin, a neighbouring step of the KPI's staircase).
POLISH_EVALUATIONS = 80
SHORT_POLISH_EVALUATIONS = 20
LARGE_GAIN = 0.01
#: A source beats a reference when its KPI is lower by more than this share (rounding of a
#: re-simulation is far below it).
MARGIN = 1e-9

PARAMS = ("kp", "ti", "td")

Evaluate = Callable[..., list[float]]


def candidate_sources(
    worst: Sequence[int],
    scored_ids: Sequence[int],
    eta_by_index: Mapping[int, float | None],
    limit: int,
) -> list[int]:
    """The scenarios whose optima are scored on every scenario: the worst cases ``worst``
    first, then scenarios of ``scored_ids`` spread evenly over them ordered by eta (lowest
    first), ``limit`` at most, each once."""
    out = [i for i in worst if i in scored_ids]
    rest = sorted(
        (i for i in scored_ids if i not in worst), key=lambda i: (eta_by_index.get(i) or 0.0, i)
    )
    room = max(0, limit - len(out))
    if rest and room:
        picks = np.unique(np.linspace(0, len(rest) - 1, min(room, len(rest))).round().astype(int))
        out += [rest[k] for k in picks]
    return list(dict.fromkeys(out))[:limit]


def nearest_neighbours(points: np.ndarray, k: int) -> np.ndarray:
    """For each row of ``points`` (shape (n, d), each column normalised to its span), the
    indices of its ``k`` nearest other rows (Euclidean), nearest first: shape (n, min(k,
    n - 1)). Ties go to the lower index. Rows are compared in blocks, so memory stays
    O(block * n)."""
    n = len(points)
    k = max(0, min(k, n - 1))
    if k == 0:
        return np.zeros((n, 0), dtype=int)
    span = np.ptp(points, axis=0) if points.size else np.zeros(0)
    unit = (points - points.min(axis=0)) / np.where(span > 0, span, 1.0)
    out = np.empty((n, k), dtype=int)
    block = 256
    for start in range(0, n, block):
        rows = unit[start : start + block]
        d2 = ((rows[:, None, :] - unit[None, :, :]) ** 2).sum(axis=2)
        d2[np.arange(len(rows)), np.arange(start, start + len(rows))] = np.inf
        out[start : start + len(rows)] = np.argsort(d2, axis=1, kind="stable")[:, :k]
    return out


def sources_by_target(
    results: Sequence[Mapping[str, Any]],
    targets: Sequence[int],
    shared: Sequence[int],
    *,
    neighbours: int = NEIGHBOURS,
) -> dict[int, list[int]]:
    """Per target scenario index: the scenario indices whose optima are scored on it (the
    shared ones and its nearest neighbours among ``targets``, never itself)."""
    by_index = {s["index"]: s for s in results}
    names = sorted({k for i in targets for k in by_index[i]["parameters"]})
    points = np.array(
        [[float(by_index[i]["parameters"].get(k, 0.0)) for k in names] for i in targets],
        dtype=float,
    ).reshape(len(targets), len(names))
    near = nearest_neighbours(points, neighbours)
    out = {}
    for row, i in enumerate(targets):
        picks = list(shared) + [targets[j] for j in near[row]]
        out[i] = [j for j in dict.fromkeys(picks) if j != i]
    return out


def optimum_of(result: Mapping[str, Any]) -> tuple[float, float, float]:
    """(kp, ti, td) of a scenario's reference."""
    return tuple(float(result["reference"][k]) for k in PARAMS)


def cross_check(
    cfg,
    results: Sequence[MutableMapping[str, Any]],
    *,
    evaluate: Evaluate,
    polish: Callable[..., dict | None],
    map_fn: Callable | None = None,
    neighbours: int = NEIGHBOURS,
) -> list[dict]:
    """Cross-check the references of ``results`` (scenario results of one run, changed in
    place) and return the scored values [{"source", "target", "kpi", "at_least"}] (source:
    the scenario whose optimum ran, target: the scenario it ran on; kpi null where the run
    failed or stopped early, worse than the reference: ``at_least`` is then its KPI so far).

    The feasible scenarios with a reference are checked. ``evaluate(config_json,
    parameters_json, candidates, u_start, limit)`` gives the index KPI of each (kp, ti, td) on
    one scenario, or a ``kpi.Partial`` above ``limit`` (``pipeline.evaluate_candidates``);
    ``polish(config_json, parameters_json, start, u_start, budget)`` the polished reference
    from ``start`` on one scenario in ``budget`` simulations (:func:`polish_on` with the pipeline's prepared scenarios), or
    None. ``map_fn`` (builtin map by default)
    spreads both over the scenarios, keyed by the second iterable.
    """
    index = cfg.kpi.index
    mapper = map_fn or map
    checked = _checked(results, index)
    if len(checked) < 2:
        return []
    by_index = {s["index"]: s for s in checked}
    targets = sorted(by_index)
    sources = _sources(cfg, by_index, targets, neighbours)
    config_json = json.dumps(cfg.to_dict(), sort_keys=True)
    # A source matters only if it beats the reference: its run stops once it is worse.
    own = {i: float(by_index[i]["reference"]["kpis"][index]) for i in targets}
    rows = mapper(
        evaluate,
        [config_json] * len(targets),
        [_key(by_index[i]) for i in targets],
        [[optimum_of(by_index[j]) for j in sources[i]] for i in targets],
        [_start_u(by_index[i]) for i in targets],
        [own[i] for i in targets],
    )
    scored, beaten, gain = [], {}, {}
    for i, values in zip(targets, rows, strict=True):
        scored += [_scored(j, i, v) for j, v in zip(sources[i], values, strict=True)]
        best_j, best_v = _best_source(sources[i], values, own[i] * (1 - MARGIN))
        by_index[i]["reference"].update(
            cross_checked=True, beaten_by=best_j, cross_nfev=len(values)
        )
        if best_j is not None:
            beaten[i], gain[i] = best_j, 1 - best_v / own[i]
    if beaten:
        _repair(cfg, by_index, beaten, gain, polish=polish, mapper=mapper, config_json=config_json)
    return scored


def _checked(results: Sequence[MutableMapping[str, Any]], index: str) -> list:
    """The scenarios the cross-check covers (ran, feasible, with a finite reference KPI); every
    reference gets ``cross_checked`` and ``beaten_by`` (false and None until checked)."""
    for s in results:
        if s.get("reference"):
            s["reference"].setdefault("cross_checked", False)
            s["reference"].setdefault("beaten_by", None)
    return [
        s
        for s in results
        if s.get("status") == "ok"
        and s.get("feasible") is not False
        and s.get("reference")
        and _finite((s["reference"].get("kpis") or {}).get(index))
    ]


def _sources(cfg, by_index: Mapping[int, Any], targets: Sequence[int], neighbours: int) -> dict:
    """Per target, the scenarios whose optima are scored on it: the shared sources (worst cases
    first) and its nearest neighbours."""
    eta_by_index = {i: by_index[i].get("eta") for i in targets}
    wc = cfg.kpi.worst_cases
    etas = [eta_by_index[i] for i in targets]
    worst = [
        targets[p]
        for p in analysis.select_worst_cases(etas, count=wc.count, eta_below=wc.eta_below)
    ]
    shared = candidate_sources(worst, targets, eta_by_index, MAX_SHARED)
    return sources_by_target([by_index[i] for i in targets], targets, shared, neighbours=neighbours)


def _best_source(sources: Sequence[int], values: Sequence[float], below: float):
    """The source with the lowest exact KPI under ``below``, and that KPI (None, below if none)."""
    best_j, best_v = None, below
    for j, v in zip(sources, values, strict=True):
        if _finite(v) and not isinstance(v, Partial) and v < best_v:
            best_j, best_v = j, v
    return best_j, best_v


def _repair(cfg, by_index, beaten, gain, *, polish, mapper, config_json) -> None:
    """Polish each beaten reference from the optimum that beat it (a long polish where it
    gained ``LARGE_GAIN`` or more) and keep the better of the two."""
    ids = sorted(beaten)
    polished = mapper(
        polish,
        [config_json] * len(ids),
        [_key(by_index[i]) for i in ids],
        [optimum_of(by_index[beaten[i]]) for i in ids],
        [_start_u(by_index[i]) for i in ids],
        [POLISH_EVALUATIONS if gain[i] >= LARGE_GAIN else SHORT_POLISH_EVALUATIONS for i in ids],
    )
    for i, new in zip(ids, polished, strict=True):
        _replace(cfg, by_index[i], new)


def _start_u(result: Mapping[str, Any]) -> float | None:
    return (result.get("start") or {}).get("u")


def _replace(cfg, result: MutableMapping[str, Any], new: Mapping[str, Any] | None) -> None:
    """Put the polished reference ``new`` in place of the scenario's own, and recompute eta."""
    old = result["reference"]
    index = cfg.kpi.index
    if new is None or not new["kpis"][index] < old["kpis"][index]:
        return  # the polish failed or its re-run did not confirm the gain: keep the reference
    search = {k: old.get(k) for k in ("kp", "ti", "td", "fun", "nfev", "message")}
    result["reference"] = {
        **old,
        **new,
        "nfev": old.get("nfev"),
        "cross_nfev": old["cross_nfev"] + new["nfev"],
        "message": f"{old.get('message')}; replaced by the cross-check: the optimum of "
        f"scenario {old['beaten_by']}, polished",
        "search": search,
    }
    tested = (result.get("tested") or {}).get("kpis") or {}
    if tested.get(index) is not None:
        result["eta"] = analysis.eta(new["kpis"][index], tested[index])


def polish_on(prep, start: Sequence[float], *, budget: int | None = None) -> dict:
    """A Nelder-Mead polish from ``start`` (kp, ti, td) on one prepared scenario, ``budget``
    simulations (None: ``POLISH_EVALUATIONS``): the
    reference dict {"kp", "ti", "td", "fun", "nfev", "on_bound", "kpis", "trajectory"} of the
    best point it visits (``start`` is its first)."""
    cfg = prep.cfg
    ref = cfg.simulation.reference
    found = reference.optimize_reference(
        reference.scenario_objective(prep),
        bounds={"kp": ref.kp, "ti": ref.ti, "td": ref.td},
        method="polish",
        max_evaluations=POLISH_EVALUATIONS if budget is None else budget,
        hints=[tuple(start)],
        abandon=True,
    )
    best = prep.simulate(cfg.reference_pid(*found.x))
    return {
        "kp": found.kp,
        "ti": found.ti,
        "td": found.td,
        "fun": found.fun,
        "nfev": found.nfev + 1,
        "on_bound": list(found.on_bound),
        "kpis": prep.kpis(best),
        "trajectory": best.to_dict(),
    }


def _scored(source: int, target: int, v: float) -> dict:
    """One cross-check run: its KPI, or (``at_least``) the bound at which it stopped early."""
    partial = isinstance(v, Partial)
    return {
        "source": source,
        "target": target,
        "kpi": None if partial or not _finite(v) else float(v),
        "at_least": float(v) if partial else None,
    }


def _key(result: Mapping[str, Any]) -> str:
    return json.dumps(dict(result["parameters"]), sort_keys=True)


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)
