"""Measured step tests: setpoint steps found in a trend, their KPIs, before/after, replay.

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

from assessment import cosim, kpi
from assessment.config import Config, load_config
from assessment.fmu import open_system
from assessment.scenario import make_controller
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


def replay_step(
    config: Any,
    series: Series,
    step: Mapping,
    *,
    r: str,
    y: str,
    u: str,
    disturbances: Mapping[str, str] | None = None,
    settle: float = 60.0,
) -> dict[str, Any]:
    """A measured step replayed on the model: the config's system (with its
    ``system.parameters``, e.g. a calibrated model version) and controller under the measured
    setpoint and disturbances, from the steady state at the measured y before the step, over
    the step's window.

    config: a loopcheck config (dict, path or ``assessment.config.Config``) whose simulation
    step equals the series' step. step: one entry of :func:`assess_steps`. disturbances: FMU
    input -> trend point, fed sample by sample as measured (left out, the input stays at the
    config's value). settle: the steady start is at the mean measured y over this many seconds
    before the step (at least the last sample), which averages the measurement noise out.
    Returns {"t" (s from the step), "measured": {"y", "u"}, "simulated": {"y", "u"},
    "nrmse_y", "kpis_measured", "kpis_simulated", "disturbances" (the mapping used)}.
    """
    cfg = config if isinstance(config, Config) else load_config(config)
    h = series.step
    if abs(cfg.simulation.step - h) > 1e-9 * h:
        raise ValueError(f"the config's step {cfg.simulation.step} s is not the trend's {h} s")
    k = int(np.searchsorted(series.t, step["t_step"] - 1e-6))
    sl = slice(k, k + int(round(step["window"] / h)) + 1)
    disturbances = dict(disturbances or {})
    before = {var: float(series.values[p][k - 1]) for var, p in disturbances.items()}
    system, pid, start = _replay_start(cfg, series, k, y, before, settle)
    r_before = float(series.values[r][k - 1])
    traj = cosim.simulate(
        system,
        make_controller(pid, h),
        t0=start.t,
        n_steps=sl.stop - k - 1,
        h=h,
        r=series.values[r][sl],
        z={var: series.values[p][sl] for var, p in disturbances.items()},
        inputs=dict(cfg.system.inputs),
        start=start,
        r_before=r_before,
    )
    simulated = kpi.compute_kpis(
        traj.t,
        traj.r,
        traj.y,
        traj.u,
        t_step=start.t,
        u_min=pid.u_min,
        u_max=pid.u_max,
        settling_band=cfg.kpi.settling_band,
        r_before=r_before,
        u_before=start.u,
    )
    y_meas = series.values[y][sl]
    return {
        "t": (series.t[sl] - series.t[k]).tolist(),
        "measured": {"y": y_meas.tolist(), "u": series.values[u][sl].tolist()},
        "simulated": {"y": traj.y.tolist(), "u": traj.u.tolist()},
        "nrmse_y": nrmse(y_meas, traj.y),
        "kpis_measured": step["kpis"],
        "kpis_simulated": {n: (v if math.isfinite(v) else None) for n, v in simulated.items()},
        "disturbances": disturbances,
    }


def _replay_start(cfg: Config, series: Series, k: int, y: str, inputs: dict, settle: float):
    """The system bound to the loop, the PID and the steady state at the measured y before
    sample k (mean over ``settle`` s) with the disturbances at their values before the step."""
    h = series.step
    system = open_system(
        cfg.system.resolve_fmu(), fmi_type=cfg.system.fmi_type, parameters=cfg.system.parameters
    )
    system.bind(y=cfg.system.y, u=cfg.system.u, r=cfg.system.r, u_scale=cfg.system.u_scale)
    pid = cfg.pid()
    first = max(0, k - max(1, int(round(settle / h))))
    y_before = series.values[y][first:k]
    start = cosim.find_steady_state(
        system,
        y_target=float(np.mean(y_before[np.isfinite(y_before)])),
        u_min=pid.u_min,
        u_max=pid.u_max,
        action=pid.action,
        inputs={**cfg.system.inputs, **inputs},
        t_end=cfg.simulation.n_init * h,
        h=h,
    )
    return system, pid, start
