"""The gain-scheduling hint: whether sets per region of the operating envelope would beat the
one suggested set by more than a stated share of its mean eta, and which regions and sets.

It uses only the sets the suggestion's search has scored already (no new simulation); the
suggestion (``assessment.advice.suggestion``) reports it beside its choice."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from assessment.advice.analysis import eta_of
from assessment.advice.checks import Constraints, Gains, excess


def scheduling_hint(
    evaluated: Sequence[tuple[Gains, Mapping[int, Mapping[str, Any]]]],
    chosen: Gains,
    parameters: Mapping[int, Mapping[str, float]],
    kpi_opt: Mapping[int, float],
    cons: Constraints,
    *,
    min_gain: float,
    min_region: int = 3,
) -> dict[str, Any]:
    """Whether per-region sets beat the one set by more than ``min_gain`` of its mean eta.

    Regions: the feasible scenarios split at the median of one design parameter (each
    parameter tried; at least ``min_region`` scenarios a side). Each region takes, among the
    sets the search has scored (no new simulation), the one with the largest worst-case eta in
    the region that meets the constraints there. The gain is mean eta with the regions' sets
    over mean eta with ``chosen``, minus 1; the best split is reported. Returns {"worthwhile",
    "gain", "min_gain", "mean_eta_single", "mean_eta_scheduled", "parameter", "regions":
    [{"range": [lo, hi], "scenarios", "kp", "ti", "td", "worst_eta", "mean_eta"}]}.
    """
    table = dict(evaluated)
    ids = [i for i in kpi_opt if i in parameters]
    base = table.get(chosen)
    out: dict[str, Any] = {"worthwhile": False, "gain": None, "min_gain": min_gain}
    if base is None or len(ids) < 2 * min_region:
        return out
    single = float(np.mean([eta_of(base.get(i), kpi_opt[i]) for i in ids]))
    out["mean_eta_single"] = single
    best = None
    for name in parameters[ids[0]]:
        values = np.array([parameters[i][name] for i in ids], dtype=float)
        cut = float(np.median(values))
        sides = [
            [i for i, v in zip(ids, values, strict=True) if v <= cut],
            [i for i, v in zip(ids, values, strict=True) if v > cut],
        ]
        if min(len(s) for s in sides) < min_region:
            continue
        regions = [_region_set(table, side, kpi_opt, cons) for side in sides]
        if any(r is None for r in regions):
            continue
        scheduled = float(np.mean([e for r in regions for e in r["etas"]]))
        if best is None or scheduled > best[0]:
            lo, hi = float(values.min()), float(values.max())
            ranges = [[lo, cut], [cut, hi]]
            best = (scheduled, name, regions, ranges)
    if best is None:
        return out
    scheduled, name, regions, ranges = best
    gain = scheduled / single - 1.0 if single > 0 else math.inf
    out.update(
        worthwhile=gain > min_gain,
        gain=gain,
        mean_eta_scheduled=scheduled,
        parameter=name,
        regions=[
            {
                "range": rng,
                "scenarios": r["ids"],
                "kp": r["x"][0],
                "ti": r["x"][1],
                "td": r["x"][2],
                "worst_eta": min(r["etas"]),
                "mean_eta": float(np.mean(r["etas"])),
            }
            for r, rng in zip(regions, ranges, strict=True)
        ],
    )
    return out


def _region_set(table, ids, kpi_opt, cons) -> dict[str, Any] | None:
    """The scored set with the largest worst-case eta over ``ids`` that meets the constraints
    there, with its etas; None if no set does."""
    best = None
    for x, rows in table.items():
        if any(excess(rows.get(i), cons) > 0 for i in ids):
            continue
        etas = [eta_of(rows.get(i), kpi_opt[i]) for i in ids]
        if best is None or min(etas) > min(best["etas"]):
            best = {"x": x, "etas": etas, "ids": list(ids)}
    return best
