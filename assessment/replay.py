"""A measured step replayed on the model: the config's system and controller under the measured
setpoint and disturbances, from the steady state at the measured y before the step, over the
step's window (the steps themselves: ``assessment.measured``).

This runs FMU code: the CLI and the web app's workers call it in a sandbox
(``assessment.sandbox``), never the web process.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from assessment import cosim, kpi
from assessment.config import Config, load_config
from assessment.fmu import open_system
from assessment.measured import nrmse
from assessment.scenario import make_controller
from assessment.trends import Series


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
