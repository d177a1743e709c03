"""Measured step tests: setpoint steps found in a trend, their KPIs, before/after, replay.

Units: the setpoint and the process variable are compared in one unit, ``unit`` (default: the
process variable's as the series has it); each point is converted into it from its own unit
(``Series.units``), so a setpoint logged in degC beside a y converted to the FMU's K gives the
right errors. KPIs of differences are in that unit's difference unit (K for a degC trend). Two
points whose units do not convert into each other, or a unit known for one and not the other,
are refused with the points named. The controller output is in % (a ratio 0-1 is converted).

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
from assessment.units import UnitError, canonical, converter, difference_unit, dimension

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
    Every point fed to the model is converted from its unit in the series to the unit of the
    FMU variable it drives (r and y: y's); the simulated y comes back in the step's ``unit``
    (y's unit in the series if the step has none), so measured and simulated y, r and the KPIs
    are in one unit. Returns {"t" (s from the step), "measured": {"y", "u"}, "simulated":
    {"y", "u"}, "unit", "nrmse_y", "kpis_measured", "kpis_simulated", "disturbances" (the
    mapping used)}.
    """
    cfg = config if isinstance(config, Config) else load_config(config)
    h = series.step
    if abs(cfg.simulation.step - h) > 1e-9 * h:
        raise ValueError(f"the config's step {cfg.simulation.step} s is not the trend's {h} s")
    k = int(np.searchsorted(series.t, step["t_step"] - 1e-6))
    sl = slice(k, k + int(round(step["window"] / h)) + 1)
    disturbances = dict(disturbances or {})
    system = open_system(
        cfg.system.resolve_fmu(), fmi_type=cfg.system.fmi_type, parameters=cfg.system.parameters
    )
    model_unit = _variable_unit(system, cfg.system.y)
    loop, _ = loop_values(series, r=r, y=y, u=u, unit=model_unit)
    z = {var: _in_unit(series, p, _variable_unit(system, var)) for var, p in disturbances.items()}
    before = {var: float(z[var][k - 1]) for var in disturbances}
    pid, start = _replay_start(cfg, system, loop["y"], k, h, before, settle)
    r_before = float(loop["r"][k - 1])
    traj = cosim.simulate(
        system,
        make_controller(pid, h),
        t0=start.t,
        n_steps=sl.stop - k - 1,
        h=h,
        r=loop["r"][sl],
        z={var: z[var][sl] for var in disturbances},
        inputs=dict(cfg.system.inputs),
        start=start,
        r_before=r_before,
    )
    unit = step.get("unit") or canonical(series.units.get(y)) or model_unit
    back = converter(model_unit, unit) if unit and model_unit else converter(None, None)
    simulated = kpi.compute_kpis(
        traj.t,
        back(traj.r),
        back(traj.y),
        traj.u,
        t_step=start.t,
        u_min=pid.u_min,
        u_max=pid.u_max,
        settling_band=cfg.kpi.settling_band,
        r_before=float(back(np.array([r_before]))[0]),
        u_before=start.u,
    )
    y_meas = back(loop["y"][sl])
    y_sim = back(traj.y)
    return {
        "t": (series.t[sl] - series.t[k]).tolist(),
        "unit": unit,
        "measured": {"y": y_meas.tolist(), "u": loop["u"][sl].tolist()},
        "simulated": {"y": y_sim.tolist(), "u": traj.u.tolist()},
        "nrmse_y": nrmse(y_meas, y_sim),
        "kpis_measured": step["kpis"],
        "kpis_simulated": {n: (v if math.isfinite(v) else None) for n, v in simulated.items()},
        "disturbances": disturbances,
    }


def _variable_unit(system, name: str) -> str | None:
    v = system.info.variable(name)
    return None if v is None else canonical(v.unit)


def _in_unit(series: Series, point: str, unit: str | None) -> np.ndarray:
    try:
        return converter(series.units.get(point), unit)(series.values[point])
    except UnitError as exc:
        raise UnitError(f"point '{point}': {exc.message}", code=exc.code) from None


def _replay_start(cfg: Config, system, y: np.ndarray, k: int, h: float, inputs: dict, settle):
    """The PID and the steady state at the measured y (in the FMU's unit) before sample k
    (mean over ``settle`` s) with the disturbances at their values before the step; binds
    the system to the loop."""
    system.bind(y=cfg.system.y, u=cfg.system.u, r=cfg.system.r, u_scale=cfg.system.u_scale)
    pid = cfg.pid()
    first = max(0, k - max(1, int(round(settle / h))))
    y_before = y[first:k]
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
    return pid, start
