"""AixCaliBuHA's default calibration of bench_calibration.py's case, run in an environment
that has ``aixcalibuha`` (it pins its own numpy, pandas and fmpy, so it lives in a venv of its
own): ``python -m venv /tmp/aix && /tmp/aix/bin/pip install aixcalibuha``.

    /tmp/aix/bin/python bench/aixcalibuha_arm.py CASE.json WORKDIR [MAXITER]

CASE.json (written by bench_calibration.py): the FMU, the parameters held, the tuners with
bounds and start values, the goals, the trend's samples of day 1 in the FMU's units (inputs,
measured goals; gaps as null, the inputs held over them), the scored intervals (the gap-free
stretches after the warm-up). The FMU is run through ebcpy's FMU_API over the whole class,
each goal's NRMSE over the scored intervals, their mean the objective, scipy's differential
evolution through AixCaliBuHA's ``Calibrator.calibrate(framework="scipy_differential_evolution",
method="best1bin")`` with its default settings (popsize 15, tol 0.01, maxiter 1000, polish).
Prints one JSON line: simulations (calls of the simulation API), wall time (s), values.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from aixcalibuha import CalibrationClass, Calibrator, Goals, TunerParas
from ebcpy import FMU_API


def frame(columns: dict, t: np.ndarray) -> pd.DataFrame:
    data = {
        k: np.array([np.nan if v is None else v for v in vals], float)
        for k, vals in columns.items()
    }
    return pd.DataFrame(data, index=t)


def main() -> None:
    case = json.loads(Path(sys.argv[1]).read_text(encoding="utf-8"))
    work = Path(sys.argv[2])
    work.mkdir(parents=True, exist_ok=True)
    options = {"maxiter": int(sys.argv[3])} if len(sys.argv) > 3 else {}
    logging.disable(logging.INFO)
    t = np.array(case["t"], dtype=float)
    inputs = frame(case["inputs"], t).ffill().bfill()
    measured = frame(case["measured"], t)
    sim = FMU_API(model_name=case["fmu"], working_directory=work, n_cpu=1, log_fmu=False)
    sim.set_sim_setup(
        {
            "start_time": case["start"],
            "stop_time": case["stop"],
            "output_interval": case["step"],
            "fixedstepsize": case["step"],
        }
    )
    calls = [0]
    simulate = sim.simulate

    def counting(*args, **kwargs):
        calls[0] += 1
        return simulate(*args, **kwargs)

    sim.simulate = counting
    goals = Goals(
        meas_target_data=measured,
        variable_names={g["name"]: [g["name"], g["simulated"]] for g in case["goals"]},
        statistical_measure="NRMSE",
    )
    tuners = TunerParas(
        names=[x["name"] for x in case["tuners"]],
        initial_values=[x["start"] for x in case["tuners"]],
        bounds=[(x["low"], x["high"]) for x in case["tuners"]],
    )
    cls = CalibrationClass(
        name="all tuners",
        start_time=case["start"],
        stop_time=case["stop"],
        goals=goals,
        tuner_paras=tuners,
        relevant_intervals=[tuple(i) for i in case["intervals"]],
        inputs=inputs,
    )
    calibrator = Calibrator(
        working_directory=work,
        sim_api=sim,
        calibration_class=cls,
        fixed_parameters=case["fixed"],
        verbose_logging=False,
        save_files=False,
    )
    started = time.perf_counter()
    result = calibrator.calibrate(
        framework="scipy_differential_evolution", method="best1bin", **options
    )
    wall = time.perf_counter() - started
    values = {k: float(v) for k, v in result.items()}
    print(json.dumps({"simulations": calls[0], "wall": wall, "values": values}))


if __name__ == "__main__":
    main()
