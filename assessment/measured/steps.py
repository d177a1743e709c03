"""Measured step tests: setpoint steps found in a trend, their KPIs, before/after, replay.

Units: the setpoint and the process variable are compared in one unit, ``unit`` (default: the
process variable's as the series has it); each point is converted into it from its own unit
(``Series.units``), so a setpoint logged in degC beside a y converted to the FMU's K gives the
right errors. KPIs of differences are in that unit's difference unit (K for a degC trend). Two
points whose units do not convert into each other, or a unit known for one and not the other,
are refused with the points named. The controller output is in % (a ratio 0-1 is converted).

A measured step is assessed exactly as a simulated one (:func:`assessment.advice.kpi.compute_kpis`):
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

from assessment.acceptance.measures import Run
from assessment.advice import kpi
from assessment.measured.trends import Series, iso
from assessment.measured.units import UnitError, canonical, converter, difference_unit, dimension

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
    unit: str | None = None,
) -> list[dict[str, Any]]:
    """Every setpoint step of a resampled trend with its KPIs.

    r, y, u: the names of the setpoint, process variable and controller output (%) points.
    window: length of the assessment window (s). steps: times marked by the user (s since the
    epoch; each is taken at the first sample at or after it); None finds them with
    :func:`find_steps`; min_size is in ``unit``. unit: the unit r and y are compared and
    reported in (None: y's). Returns per step {"t_step" (s since the epoch), "time" (ISO
    8601), "r_before", "r_after" (in ``unit``), "window" (s), "status" ("ok" or "gap"),
    "reason", "kpis", "unit", "difference_unit" (of the KPIs of y, e.g. K)}. Raises
    UnitError naming the points when r and y are not in convertible units.
    """
    t = series.t
    values, unit = loop_values(series, r=r, y=y, u=u, unit=unit)
    rs = values["r"]
    if steps is None:
        found = find_steps(rs, min_size=min_size)
    else:
        found = [int(np.searchsorted(t, s - 1e-6)) for s in steps]
        found = [k for k in found if 0 < k < t.size]
    out = []
    for n, k in enumerate(found):
        limit = found[n + 1] if n + 1 < len(found) else t.size
        end = min(int(np.searchsorted(t, t[k] + window + 1e-6, side="right")), limit)
        entry = _assess_one(series, values, k, end, u_min, u_max, settling_band)
        out.append({**entry, "unit": unit, "difference_unit": difference_unit(unit)})
    return out


def step_runs(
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
    unit: str | None = None,
) -> list[dict[str, Any]]:
    """The measured steps as the windows acceptance criteria judge
    (``assessment.acceptance.verdicts.judge_steps``): the steps of :func:`assess_steps` (same
    arguments, same windows), each with its "run" (an ``assessment.acceptance.measures.Run``,
    r and y in ``unit``) or, for a step with a gap in its window, None and the "reason"."""
    t = series.t
    values, unit = loop_values(series, r=r, y=y, u=u, unit=unit)
    out = []
    found = assess_steps(
        series, r=r, y=y, u=u, window=window, steps=steps, min_size=min_size, unit=unit
    )
    for step in found:
        entry = {k: step[k] for k in ("t_step", "time", "r_before", "r_after", "unit")}
        if step["status"] != "ok":
            out.append({**entry, "run": None, "reason": step["reason"]})
            continue
        k = int(np.searchsorted(t, step["t_step"]))
        end = int(np.searchsorted(t, step["t_step"] + step["window"] + 1e-6, side="right"))
        run = Run(
            tau=t[k:end] - t[k],
            r=values["r"][k:end],
            y=values["y"][k:end],
            u=values["u"][k:end],
            r_before=float(values["r"][k - 1]),
            u_before=float(values["u"][k - 1]),
            u_min=u_min,
            u_max=u_max,
        )
        out.append({**entry, "run": run, "reason": None})
    return out


def loop_values(
    series: Series, *, r: str, y: str, u: str, unit: str | None = None
) -> tuple[dict[str, np.ndarray], str | None]:
    """({"r", "y", "u"}: the loop's samples, r and y in one unit, u in %; that unit).

    unit None takes y's. A point without a unit beside one with a unit, or two units of
    different dimensions, raise UnitError naming the points."""
    ur, uy = series.units.get(r), series.units.get(y)
    if (ur is None) != (uy is None):
        missing, known = (r, y) if ur is None else (y, r)
        raise UnitError(
            f"point '{missing}' has no unit while '{known}' is in "
            f"{ur or uy}: give '{missing}' its unit (in the header, e.g. '{missing} [degC]', "
            "or in the mapping)",
            code="unit_missing",
        )
    unit = canonical(unit) if unit is not None else canonical(uy)
    out = {}
    for key, name, source in (("r", r, ur), ("y", y, uy)):
        try:
            out[key] = converter(source, unit)(series.values[name])
        except UnitError:
            raise UnitError(
                f"the setpoint '{r}' ({ur}) and the process variable '{y}' ({uy}) are not in "
                f"units that convert into each other{f' and into {unit}' if unit else ''}",
                code="unit_mismatch",
            ) from None
    out["u"] = percent(series, u)
    return out, unit


def percent(series: Series, u: str) -> np.ndarray:
    """The controller output in % (a point in a ratio unit such as 1 is converted)."""
    unit = series.units.get(u)
    if unit is None or canonical(unit) == "%":
        return np.asarray(series.values[u], dtype=float)
    if dimension(unit) != "ratio":
        raise UnitError(
            f"the controller output '{u}' is in {unit}, not in % or another ratio",
            code="unit_mismatch",
        )
    return converter(unit, "%")(series.values[u])


def _assess_one(series, values, k, end, u_min, u_max, band) -> dict[str, Any]:
    t = series.t
    rs, ys, us = values["r"], values["y"], values["u"]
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
    units = {s.get("unit") for s in (*before, *after) if s["status"] == "ok"}
    if len(units) > 1:
        raise UnitError(
            f"the steps before and after are in different units ({', '.join(map(str, units))}):"
            " assess both in one unit",
            code="unit_mismatch",
        )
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
