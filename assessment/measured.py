"""Measured step tests: setpoint steps found in a trend, their KPIs, before/after (the replay
of a step on the model is ``assessment.replay``).

A measured step is assessed exactly as a simulated one (:func:`assessment.kpi.compute_kpis`):
the window starts at the first sample with the new setpoint (t_step), r_before and u_before
are the setpoint and controller output of the sample just before it, and the window runs for
``window`` seconds (the simulation's ``time - initialization_time``), cut short at the next
step. A step whose window (or the sample before it) touches a gap of the trend is reported
with its reason and no KPIs.

:func:`nrmse` is the paper's eq. 5: the root mean square of measured - simulated over the
samples, divided by the range (max - min) of the measured values.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from assessment import kpi
from assessment.trends import Series, iso

_NAN = float("nan")


def nrmse(measured: np.ndarray, simulated: np.ndarray) -> float:
    """Eq. 5: sqrt(mean((y - y_sim)^2)) / (max(y) - min(y)) over the finite pairs (NaN if
    fewer than two, or the measured values are constant)."""
    y = np.asarray(measured, dtype=float)
    s = np.asarray(simulated, dtype=float)
    ok = np.isfinite(y) & np.isfinite(s)
    if np.count_nonzero(ok) < 2:
        return _NAN
    span = float(np.max(y[ok]) - np.min(y[ok]))
    if span <= 0:
        return _NAN
    return float(np.sqrt(np.mean((y[ok] - s[ok]) ** 2)) / span)


def find_steps(r: np.ndarray, *, min_size: float = 0.5) -> list[int]:
    """Indices k where the setpoint changes by at least ``min_size`` (its unit, e.g. K) from
    sample k-1 to k; NaN samples are never a step's either side."""
    r = np.asarray(r, dtype=float)
    d = np.abs(np.diff(r))
    return [int(k) + 1 for k in np.flatnonzero(np.isfinite(d) & (d >= min_size))]


def assess_steps(
    series: Series,
    *,
    r: str,
    y: str,
    u: str,
    window: float,
    steps: Iterable[float] | None = None,
    min_size: float = 0.5,
    u_min: float = 0.0,
    u_max: float = 100.0,
    settling_band: float = 0.05,
) -> list[dict[str, Any]]:
    """Every setpoint step of a resampled trend with its KPIs.

    r, y, u: the names of the setpoint, process variable and controller output (%) points.
    window: length of the assessment window (s). steps: times marked by the user (s since the
    epoch; each is taken at the first sample at or after it); None finds them with
    :func:`find_steps`. Returns per step {"t_step" (s since the epoch), "time" (ISO 8601),
    "r_before", "r_after", "window" (s), "status" ("ok" or "gap"), "reason", "kpis"}.
    """
    t = series.t
    rs = series.values[r]
    if steps is None:
        found = find_steps(rs, min_size=min_size)
    else:
        found = [int(np.searchsorted(t, s - 1e-6)) for s in steps]
        found = [k for k in found if 0 < k < t.size]
    out = []
    for n, k in enumerate(found):
        limit = found[n + 1] if n + 1 < len(found) else t.size
        end = min(int(np.searchsorted(t, t[k] + window + 1e-6, side="right")), limit)
        out.append(_assess_one(series, k, end, r, y, u, u_min, u_max, settling_band))
    return out


def _assess_one(series, k, end, r, y, u, u_min, u_max, band) -> dict[str, Any]:
    t = series.t
    rs, ys, us = (series.values[n] for n in (r, y, u))
    entry = {
        "t_step": float(t[k]),
        "time": iso(float(t[k])),
        "r_before": float(rs[k - 1]),
        "r_after": float(rs[k]),
        "window": float(t[end - 1] - t[k]),
        "status": "ok",
        "reason": None,
        "kpis": dict.fromkeys(kpi.ALL_NAMES),
    }
    if not series.valid[k - 1 : end].all():
        first = k - 1 + int(np.argmin(series.valid[k - 1 : end]))
        entry["status"] = "gap"
        entry["reason"] = f"the trend has a gap at {iso(float(t[first]))} inside the window"
        return entry
    sl = slice(k - 1, end)
    values = kpi.compute_kpis(
        t[sl] - t[k],
        rs[sl],
        ys[sl],
        us[sl],
        t_step=0.0,
        u_min=u_min,
        u_max=u_max,
        settling_band=band,
        r_before=float(rs[k - 1]),
        u_before=float(us[k - 1]),
    )
    entry["kpis"] = {n: (v if math.isfinite(v) else None) for n, v in values.items()}
    return entry


def compare(
    before: Sequence[Mapping], after: Sequence[Mapping], *, names: Iterable[str] = kpi.ALL_NAMES
) -> dict[str, dict[str, float | None]]:
    """The measured improvement from the steps of one trend (``before``, e.g. the tested
    parameters) to those of another (``after``, e.g. improved ones): per KPI the mean over
    the assessed steps of each and improvement = 1 - mean_after / mean_before (0.85 = 85 %
    lower; None when a mean is missing or mean_before is 0)."""
    out = {}
    for name in names:
        b = _mean(s["kpis"][name] for s in before if s["status"] == "ok")
        a = _mean(s["kpis"][name] for s in after if s["status"] == "ok")
        better = None if a is None or not b else 1.0 - a / b
        out[name] = {"before": b, "after": a, "improvement": better}
    return out


def _mean(values: Iterable[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None
