"""A measured step replayed on the model: the config's system and controller under the measured
setpoint and disturbances, from the steady state at the measured y before the step, over the
step's window (the steps themselves: ``assessment.measured.steps``).

This runs FMU code: the CLI and the web app's workers call it in a sandbox
(``assessment.loop.sandbox``), never the web process.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from assessment.advice import kpi
from assessment.config.loading import Config, load_config
from assessment.fmi.fmu import open_system
from assessment.loop import cosim
from assessment.loop.scenario import make_controller
from assessment.measured.steps import loop_values, nrmse
from assessment.measured.trends import Series
from assessment.measured.units import UnitError, canonical, converter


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

    config: a loopcheck config (dict, path or ``assessment.config.loading.Config``) whose simulation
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
    port, pid, start = _replay_start(cfg, system, loop["y"], k, h, before, settle)
    r_before = float(loop["r"][k - 1])
    traj = cosim.simulate(
        port,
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
    """The loop's port onto the system (bound to the loop here), the PID and the steady state
    at the measured y (in the FMU's unit) before sample k (mean over ``settle`` s) with the
    disturbances at their values before the step."""
    port = system.bind(y=cfg.system.y, u=cfg.system.u, r=cfg.system.r, u_scale=cfg.system.u_scale)
    pid = cfg.pid()
    first = max(0, k - max(1, int(round(settle / h))))
    y_before = y[first:k]
    start = cosim.find_steady_state(
        port,
        y_target=float(np.mean(y_before[np.isfinite(y_before)])),
        u_min=pid.u_min,
        u_max=pid.u_max,
        action=pid.action,
        inputs={**cfg.system.inputs, **inputs},
        t_end=cfg.simulation.n_init * h,
        h=h,
    )
    return port, pid, start
