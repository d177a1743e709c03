"""Cost of the bundled models: build time and one hour of co-simulation per model.

    python bench/bench_models.py

Prints a table; no assertions (figures depend on the machine).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

import models  # noqa: E402

CASES = {"fopdt": ("u", 1.0), "reheater": ("pump_speed", 1.0), "room": ("valve_position", 10.0)}


def bench_build() -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        models.build(out_dir=Path(tmp))
        return time.perf_counter() - t0


def bench_run(name: str, u: str, h: float, seconds: float = 3600.0) -> tuple[float, float]:
    """Wall time (s) of initialization and of `seconds` of simulated time through FMU2Slave."""
    path = models.fmu_path(name)
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=name, instanceName="b")
    fmu.instantiate()
    t0 = time.perf_counter()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr[u]], [30.0])
    fmu.exitInitializationMode()
    t_init = time.perf_counter() - t0
    n = int(seconds / h)
    t0 = time.perf_counter()
    t = 0.0
    for k in range(n):
        fmu.setReal([vr[u]], [30.0 + 20.0 * ((k // 300) % 2)])
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
    t_run = time.perf_counter() - t0
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    return t_init, t_run


def main() -> None:
    print(f"build of all FMUs (FMI 2.0 + 3.0): {bench_build():.2f} s")
    print(f"{'model':<10} {'step s':>7} {'init ms':>9} {'1 h run ms':>11} {'us/step':>8}")
    for name, (u, h) in CASES.items():
        t_init, t_run = bench_run(name, u, h)
        steps = 3600.0 / h
        print(
            f"{name:<10} {h:>7g} {t_init * 1e3:>9.2f} {t_run * 1e3:>11.1f} "
            f"{t_run / steps * 1e6:>8.1f}"
        )


if __name__ == "__main__":
    main()
