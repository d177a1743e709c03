"""A synthetic calibration problem from the bundled reheater, with known true parameters.

The reheater runs open loop (both internal PIs off) on varying commands and boundary
conditions: pump speed and valve position step between random levels every 10-45 min, the air
volume flow every 1-3 h, the air inlet temperature follows a daily sine, the supply temperature
a half-day one. A few parameters are changed from the model description's values by known
factors (the "true" plant); the outputs of that plant get measurement noise (0.1 K on
temperatures, 1 % of the value on the flow) and are written as a BMS would log them: local time
of Europe/Berlin (the default start puts the end of daylight saving time on day 1), semicolons,
decimal commas, degC, m3/h, the valve position logged on change only, and gaps (rows left out).
The commands and boundary conditions are written without noise.

The calibration config that goes with it fits the pump characteristic to the flow first, then
the thermal parameters to the air outlet and forward temperatures, on day 1, and validates on
day 2.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np

from assessment import pipeline
from assessment.fmi.bundled import fmu_path
from assessment.fmi.fmu_description import describe_model
from assessment.measured.calibration import Simulator

#: parameter -> (true / model description value, bounds)
DEFAULT_CHANGES = {
    "V_flow_max": (0.9, (3e-4, 1e-3)),
    "Q_nom": (0.85, (25000.0, 70000.0)),
    "tau_air_sensor": (1.5, (20.0, 400.0)),
    "UA_pipe": (1.6, (0.05, 1.5)),
}
FIXED = {"pump_control": 0, "valve_control": 0}
#: 24 Oct 2026 22:00 UTC: day 1 holds the end of DST in Europe/Berlin (25 Oct 01:00 UTC)
DEFAULT_START = datetime(2026, 10, 24, 22, 0, tzinfo=UTC).timestamp()
ZONE = "Europe/Berlin"


def _levels(rng, n: int, h: float, low: float, high: float, dwell: tuple[float, float]):
    out, k = np.empty(n), 0
    while k < n:
        length = max(1, int(rng.uniform(*dwell) / h))
        out[k : k + length] = rng.uniform(low, high)
        k += length
    return out


def inputs(n: int, h: float, seed: int) -> dict[str, np.ndarray]:
    """The commands and boundary conditions at t = k*h, k < n (FMU units)."""
    rng = np.random.default_rng(seed)
    t = h * np.arange(n)
    return {
        "pump_speed": _levels(rng, n, h, 15.0, 95.0, (600.0, 2700.0)),
        "valve_position": np.round(_levels(rng, n, h, 15.0, 95.0, (600.0, 2700.0)), 1),
        "T_air_in": 283.15 + 5.0 * np.sin(2 * math.pi * t / 86400.0),
        "V_air": _levels(rng, n, h, 1.3, 2.0833, (3600.0, 10800.0)),
        "T_supply": 333.15 + 4.0 * np.sin(2 * math.pi * t / 43200.0 + 1.0),
    }


def reheater_problem(
    folder: str | Path,
    *,
    hours: float = 48.0,
    step: float = 60.0,
    seed: int = 0,
    changes: dict | None = None,
    start: float = DEFAULT_START,
    gaps: list[tuple[float, float]] | None = None,
) -> dict:
    """Write the trend CSV into ``folder`` and return {"config" (the calibration config,
    day 1 for the classes, day 2 for validation, each hours/2 long), "true", "nominal",
    "trend" (path), "inputs", "outputs" (noise-free)}.

    changes: parameter -> (factor, bounds), default DEFAULT_CHANGES. gaps: (from, to) in s
    from the start whose rows are left out; default one of 45 min on each day.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    changes = DEFAULT_CHANGES if changes is None else changes
    nominal, true = true_parameters(changes)
    n = int(round(hours * 3600.0 / step)) + 1
    u = inputs(n, step, seed)
    t = start + step * np.arange(n)
    outputs = ["T_air_out", "T_f_out", "V_flow_primary"]
    sim = Simulator(fmu_path("reheater"), t=t, inputs=u, outputs=outputs, fixed=FIXED)
    clean = sim.run(true, 0, n)
    rng = np.random.default_rng(seed + 1)
    measured = {
        "T_air_out": clean["T_air_out"] + rng.normal(0.0, 0.1, n),
        "T_f_out": clean["T_f_out"] + rng.normal(0.0, 0.1, n),
        "V_flow_primary": clean["V_flow_primary"] * (1.0 + rng.normal(0.0, 0.01, n)),
    }
    half = hours * 1800.0
    if gaps is None:
        gaps = [(0.3 * half, 0.3 * half + 2700.0), (1.5 * half, 1.5 * half + 2700.0)]
    path = folder / "reheater_trend.csv"
    _write_csv(path, t - start, start, u, measured, gaps)
    return {
        "config": _calibration_config(path, step, half, changes),
        "true": true,
        "nominal": nominal,
        "trend": path,
        "inputs": u,
        "outputs": clean,
    }


def true_parameters(changes: dict) -> tuple[dict[str, float], dict[str, float]]:
    """The model description's values of the changed parameters and the true plant's."""
    info = describe_model(fmu_path("reheater"))
    nominal = {name: float(info.variable(name).start) for name in changes}
    return nominal, {name: nominal[name] * f for name, (f, _) in changes.items()}


def _calibration_config(path: Path, step: float, half: float, changes: dict) -> dict:
    """The flow by the pump characteristic, then the temperatures by the thermal parameters,
    on day 1; day 2 validates."""
    classes = [
        {
            "name": "hydraulics",
            "start": 0.0,
            "stop": half,
            "tuners": [x for x in changes if x == "V_flow_max"],
            "goals": ["flow"],
        },
        {
            "name": "thermal",
            "start": 0.0,
            "stop": half,
            "tuners": [x for x in changes if x != "V_flow_max"],
            "goals": ["air out", "forward"],
        },
    ]
    return {
        "name": "synthetic reheater",
        "model": "reheater",
        "parameters": dict(FIXED),
        "trend": {"file": str(path), "timezone": ZONE, "change_of_value": ["valve"]},
        "step": step,
        "max_gap": 900.0,
        "warmup": 1800.0,
        "inputs": {
            "pump_speed": "pump",
            "valve_position": "valve",
            "T_air_in": "air in",
            "V_air": "air flow",
            "T_supply": "supply",
        },
        "goals": [
            {"name": "flow", "measured": "flow", "simulated": "V_flow_primary"},
            {"name": "air out", "measured": "air out", "simulated": "T_air_out"},
            {"name": "forward", "measured": "forward", "simulated": "T_f_out"},
        ],
        "tuners": [{"name": name, "bounds": list(bounds)} for name, (_, bounds) in changes.items()],
        "classes": classes if "V_flow_max" in changes else classes[1:],
        "validation": {"start": half, "stop": 2 * half},
    }


# --------------------------------------------------------------------------- a measured step

#: The step test's trend points: setpoint, air outlet temperature, pump speed, air inlet
STEP_POINTS = {"r": "Sollwert", "y": "Zuluft", "u": "Pumpe", "T_air_in": "Aussenluft"}


def step_test(
    folder: str | Path,
    *,
    seed: int = 0,
    noise: float = 0.1,
    disturbance_noise: float = 0.1,
    t_air_in: tuple[float, float] = (289.15, 283.15),
    ramp: float = 1200.0,
    start: float = DEFAULT_START,
) -> dict:
    """A measured setpoint step of the true plant's pump loop while the air inlet temperature
    falls: the bundled pump loop with DEFAULT_CHANGES applied (system.parameters), its PI
    (Kp 6 %/K, Ti 200 s), the setpoint 292.15 -> 297.55 K at the step, T_air_in ramping from
    t_air_in[0] to t_air_in[1] over ``ramp`` s from the step on. Written as a BMS logs it at
    1 s (local Berlin time, semicolons, decimal commas, degC), with 300 s of the steady state
    before the step and noise of ``noise`` K on the air outlet and ``disturbance_noise`` K on
    the air inlet temperature (the setpoint and the pump speed exact).

    Returns {"config" (the loopcheck config of the run), "trend" (path), "true" (parameters),
    "t_step" (s since the epoch), "clean" (noise-free y at the trend's samples), "points"
    (STEP_POINTS), "noise"}.
    """
    _, true = true_parameters(DEFAULT_CHANGES)
    low, high = t_air_in
    config = {
        "name": "synthetic pump loop step",
        "system": {"type": "reheater-pump-loop", "parameters": dict(true)},
        "controller": {"type": "pid", "kp": 6.0, "ti": 200.0, "td": 0.0},
        "doe": {
            "n_scenarios": 1,
            "setpoint": {"function": "step", "initial": 292.15, "final": 297.55},
            "disturbances": [
                {
                    "variable": "T_air_in",
                    "function": "ramp",
                    "initial": low,
                    "final": high,
                    "duration": ramp,
                }
            ],
        },
        "simulation": {"time": 3600.0, "initialization_time": 1800.0, "step": 1.0},
    }
    planned = pipeline.plan(config)
    run = pipeline.run_tested(planned["config"], planned["scenarios"][0])
    if run["status"] != "ok":
        raise RuntimeError(f"the synthetic step test failed: {run['error']['message']}")
    traj, pre = run["tested"]["trajectory"], 300
    clean = {
        "r": np.concatenate([np.full(pre, 292.15), traj["r"]]),
        "y": np.concatenate([np.full(pre, run["start"]["y"]), traj["y"]]),
        "u": np.concatenate([np.full(pre, run["start"]["u"]), traj["u"]]),
        "T_air_in": np.concatenate([np.full(pre, low), traj["z"]["T_air_in"]]),
    }
    rng = np.random.default_rng(seed)
    logged = dict(clean)
    for name, sd in (("y", noise), ("T_air_in", disturbance_noise)):
        logged[name] = clean[name] + rng.normal(0.0, sd, clean[name].size)
    rel = np.arange(-pre, len(traj["t"]), dtype=float)
    path = Path(folder) / "pump_step.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    header = [f"{STEP_POINTS[k]} [{'%' if k == 'u' else 'degC'}]" for k in logged]
    cells = [v if k == "u" else v - 273.15 for k, v in logged.items()]
    _write_rows(path, start + rel, header, cells, digits=5)
    return {
        "config": config,
        "trend": path,
        "true": true,
        "t_step": start,
        "clean": clean["y"],
        "points": dict(STEP_POINTS),
        "noise": noise,
    }


def _write_rows(path: Path, times, header: list[str], columns: list, *, digits: int) -> None:
    """A wide trend: Berlin local time, then the columns, semicolons and decimal commas."""
    zone = ZoneInfo(ZONE)
    lines = [";".join(["Zeit", *header])]
    for k, t in enumerate(times):
        local = datetime.fromtimestamp(float(t), UTC).astimezone(zone).replace(tzinfo=None)
        row = [f"{c[k]:.{digits}f}".replace(".", ",") for c in columns]
        lines.append(";".join([local.isoformat(sep=" "), *row]))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _write_csv(path: Path, rel: np.ndarray, start: float, u: dict, y: dict, gaps) -> None:
    zone = ZoneInfo(ZONE)
    header = "Zeit;pump [%];valve [%];air in [degC];air flow [m3/h];supply [degC];"
    header += "air out [degC];forward [degC];flow [m3/h]"
    lines = [header]
    last_valve = None
    for k, s in enumerate(rel):
        if any(a <= s < b for a, b in gaps):
            continue
        local = datetime.fromtimestamp(start + s, UTC).astimezone(zone).replace(tzinfo=None)
        valve = u["valve_position"][k]
        cells = [
            f"{u['pump_speed'][k]:.3f}",
            "" if valve == last_valve else f"{valve:.1f}",
            f"{u['T_air_in'][k] - 273.15:.3f}",
            f"{u['V_air'][k] * 3600.0:.2f}",
            f"{u['T_supply'][k] - 273.15:.3f}",
            f"{y['T_air_out'][k] - 273.15:.4f}",
            f"{y['T_f_out'][k] - 273.15:.4f}",
            f"{y['V_flow_primary'][k] * 3600.0:.5f}",
        ]
        last_valve = valve
        lines.append(local.isoformat(sep=" ") + ";" + ";".join(c.replace(".", ",") for c in cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
