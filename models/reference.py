"""The reference result of each model: a fixed open-loop input sequence and the outputs it gives.

``python -m models reference`` writes ``models/<name>/reference.csv`` from the FMI 2.0
co-simulation FMU; the tests run the same sequence through every FMU (FMI 2.0 and 3.0,
co-simulation and model exchange) and compare. Regenerate only on purpose, when a model's
equations or defaults change, and say why in the change.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .builder import fmu_path
from .spec import MODELS_DIR


@dataclass(frozen=True)
class ReferenceCase:
    """An open-loop experiment: input steps, the recorded outputs, the output interval."""

    steps: dict[str, list[tuple[float, float]]]  # input -> [(time s, value from then on)]
    outputs: tuple[str, ...]
    stop_time: float
    interval: float
    start_values: dict[str, float]


CASES: dict[str, ReferenceCase] = {
    "fopdt": ReferenceCase(
        steps={"u": [(0.0, 0.0), (10.0, 40.0), (150.0, 70.0)], "d": [(0.0, 0.0), (300.0, 3.0)]},
        outputs=("y", "u_delayed"),
        stop_time=600.0,
        interval=1.0,
        start_values={},
    ),
    "reheater": ReferenceCase(
        steps={
            "pump_speed": [(0.0, 30.0), (300.0, 60.0), (1800.0, 5.0)],
            "valve_position": [(0.0, 20.0), (900.0, 40.0)],
            "T_air_in": [(0.0, 289.15), (1500.0, 292.15)],
            "T_supply": [(0.0, 333.15)],
            "V_air": [(0.0, 7500.0 / 3600.0)],
        },
        outputs=("T_air_out", "T_f_out", "V_flow_primary", "T_return", "Q_flow"),
        stop_time=2400.0,
        interval=10.0,
        start_values={},
    ),
    "room": ReferenceCase(
        steps={
            "valve_position": [(0.0, 30.0), (3600.0, 70.0)],
            "T_out": [(0.0, 268.15), (10800.0, 278.15)],
            "T_supply": [(0.0, 333.15)],
            "Q_gains": [(0.0, 0.0), (14400.0, 300.0)],
        },
        outputs=("T_room", "T_return", "Q_flow", "V_flow"),
        stop_time=21600.0,
        interval=60.0,
        start_values={},
    ),
}


def input_table(case: ReferenceCase) -> np.ndarray:
    """The steps as fmpy's input table (a structured array; a step is two rows at its time)."""
    times = sorted({t for steps in case.steps.values() for t, _ in steps} | {case.stop_time})
    rows: list[tuple[float, ...]] = []
    names = list(case.steps)

    def value(name: str, t: float, before: bool) -> float:
        v = case.steps[name][0][1]
        for ts, vs in case.steps[name]:
            if ts < t or (ts == t and not before):
                v = vs
        return v

    for t in times:
        if t > 0 and t < case.stop_time:
            rows.append((t, *(value(n, t, True) for n in names)))
        rows.append((t, *(value(n, t, False) for n in names)))
    dtype = [("time", float)] + [(n, float) for n in names]
    return np.array(rows, dtype=dtype)


def run_case(name: str, *, fmi_version: str = "2.0", fmi_type: str = "CoSimulation") -> dict:
    """Simulate the reference case of a model with fmpy; returns name -> array (incl. time)."""
    # Imported here: fmpy takes over a second to import (-X importtime) and only the
    # reference cases simulate; building the models does not need it.
    import fmpy

    case = CASES[name]
    result = fmpy.simulate_fmu(
        str(fmu_path(name, fmi_version=fmi_version)),
        fmi_type=fmi_type,
        stop_time=case.stop_time,
        output_interval=case.interval,
        input=input_table(case),
        output=list(case.outputs),
        start_values=dict(case.start_values),
    )
    # Model exchange records event points twice; keep the values after each event.
    t = np.asarray(result["time"], dtype=float)
    keep = np.append(t[1:] != t[:-1], True)
    return {n: np.asarray(result[n], dtype=float)[keep] for n in ("time", *case.outputs)}


def reference_path(name: str) -> Path:
    return MODELS_DIR / name / "reference.csv"


def write_reference(name: str) -> Path:
    """Write models/<name>/reference.csv from the FMI 2.0 co-simulation FMU."""
    data = run_case(name)
    path = reference_path(name)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(data))
        for row in zip(*data.values(), strict=True):
            w.writerow([f"{x:.10g}" for x in row])
    return path


def read_reference(name: str) -> dict[str, np.ndarray]:
    """The stored reference result: column -> array."""
    with open(reference_path(name), newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    return {h: body[:, i] for i, h in enumerate(header)}
