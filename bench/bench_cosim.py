"""Cost of one closed-loop run (3600 steps of 1 s after a 1800 s initialisation) per master loop.

    .venv/bin/python bench/bench_cosim.py [--repeats N] [--models fopdt,reheater]

Rows, for each bundled model:
  (a) C baseline: bench/baseline_loop.c, a C program that dlopens the FMU's library and steps it
      with a PID in C (restoring the saved FMU state before each run); the limit.
  (b) cosim.simulate() with the compiled inner loop (the engine's default).
  (c) cosim.simulate() with the Python loop (raw ctypes calls, PID in Python).
  (e) a Python loop through fmpy's FMU2Slave getReal/setReal/doStep (for reference).
  (d) fmpy.simulate_fmu, open loop with an input table (no controller at all), with the FMU
      extracted beforehand: what a master loop built on simulate_fmu pays per run.
Targets (issue 2): (b) <= 1.5 x (a); (d) >= 10 x (b). Prints a table; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fmpy  # noqa: E402
from fmpy import simulate_fmu  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

import models  # noqa: E402
from assessment.fmi import fmu, fmu_description  # noqa: E402
from assessment.loop import cosim, native  # noqa: E402
from assessment.loop.controllers import PidController  # noqa: E402

H, N_INIT, N = 1.0, 1800, 3600

CASES = {
    "fopdt": dict(
        u="u",
        y="y",
        params={"K": 2.0, "T": 60.0, "L": 10.0, "y_offset": 290.0},
        y_init=300.0,
        r=305.0,
        kp=3.0,
        ti=120.0,
        td=5.0,
    ),
    "reheater": dict(
        u="pump_speed",
        y="T_air_out",
        params={},
        y_init=294.15,
        r=297.15,
        kp=11.25,
        ti=300.0,
        td=0.0,
    ),
}


def build_baseline(out_dir: Path) -> Path:
    exe = out_dir / "baseline_loop"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        [
            "gcc",
            "-O2",
            "-Wall",
            "-Werror",
            f"-I{headers}",
            str(ROOT / "bench" / "baseline_loop.c"),
            "-o",
            str(exe),
            "-ldl",
        ],
        check=True,
    )
    return exe


def timed(fn, repeats: int) -> tuple[float, object]:
    """Median wall time of fn() in ms, and its last result."""
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times), result


def bench_model(name: str, repeats: int, exe: Path, work: Path) -> list[tuple]:
    case = CASES[name]
    path = models.fmu_path(name)
    info = fmu_description.describe_model(path)
    unzip = Path(fmpy.extract(str(path), unzipdir=str(work / name)))
    md = fmpy.read_model_description(str(unzip), validate=False)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    system = fmu.open_system(path, parameters=case["params"])
    plant = system.bind(y=case["y"], u=case["u"])
    ss = cosim.find_steady_state(
        plant,
        y_target=case["y_init"],
        u_min=0.0,
        u_max=100.0,
        action="direct",
        t_end=N_INIT * H,
        h=H,
    )
    r = np.full(N + 1, case["r"])
    rows = []

    # (a) the C baseline
    lib = unzip / "binaries" / fmpy.platform / f"{info.model_identifier_cs}.so"
    args = [
        str(exe),
        str(lib),
        info.guid,
        (unzip / "resources").as_uri(),
        str(vr[case["u"]]),
        str(vr[case["y"]]),
        str(N_INIT),
        str(N),
        str(max(repeats, 50)),
        repr(ss.u),
        repr(case["r"]),
        repr(case["kp"]),
        repr(case["ti"]),
        repr(case["td"]),
        "10",
    ] + [f"{vr[k]}={v!r}" for k, v in case["params"].items()]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout.split()
    c_ms, c_y = float(out[0]), float(out[2])
    rows.append(("(a) C baseline (dlopen + PID in C)", c_ms, c_y))

    def run(native_: bool | None):
        pid = PidController(case["kp"], case["ti"], case["td"], h=H)
        return cosim.simulate(
            plant, pid, t0=N_INIT * H, n_steps=N, h=H, r=r, start=ss, native=native_
        )

    ms, traj = timed(lambda: run(None), max(repeats, 50))
    rows.append(("(b) simulate(), compiled loop", ms, float(traj.y[-1])))
    ms, traj = timed(lambda: run(False), max(repeats // 5, 5))
    rows.append(("(c) simulate(), Python loop", ms, float(traj.y[-1])))

    # (e) Python loop over fmpy's high-level API, state restored per run
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(unzip),
        modelIdentifier=info.model_identifier_cs,
        instanceName="bench",
    )
    slave.instantiate()
    for k, v in case["params"].items():
        slave.setReal([vr[k]], [v])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr[case["u"]]], [ss.u])
    slave.exitInitializationMode()
    for k in range(N_INIT):
        slave.doStep(k * H, H)
    saved = slave.getFMUstate()
    vu, vy = [vr[case["u"]]], [vr[case["y"]]]

    def fmpy_loop():
        slave.setFMUstate(saved)
        pid = PidController(case["kp"], case["ti"], case["td"], h=H)
        y = slave.getReal(vy)[0]
        pid.reset(r0=case["r"], y0=y, u0=ss.u)
        for k in range(N):
            t = N_INIT * H + k * H
            slave.setReal(vu, [pid.step(t, case["r"], y, {})])
            slave.doStep(t, H)
            y = slave.getReal(vy)[0]
        return y

    ms, y_end = timed(fmpy_loop, max(repeats // 5, 5))
    rows.append(("(e) Python loop via fmpy getReal/setReal/doStep", ms, y_end))

    # (d) fmpy simulate_fmu, open loop with an input table, pre-extracted
    # every float input in the table (u at the steady output, the others at their start
    # values), so that fmpy has nothing to complain about
    inputs = {v.name: float(v.start) for v in info.inputs if v.is_float and v.start is not None}
    inputs[case["u"]] = ss.u
    signals = np.array(
        [(0.0, *inputs.values()), (float(N), *inputs.values())],
        dtype=[("time", float)] + [(k, float) for k in inputs],
    )

    def fmpy_sim():
        return simulate_fmu(
            str(unzip),
            model_description=md,
            fmi_type="CoSimulation",
            start_time=0.0,
            stop_time=float(N),
            output_interval=H,
            input=signals,
            output=[case["y"]],
            start_values=case["params"],
        )

    ms, res = timed(fmpy_sim, max(repeats // 10, 3))
    rows.append(("(d) fmpy simulate_fmu, open loop, input table", ms, float(res[case["y"]][-1])))
    return [(name, label, ms_, c_ms, y) for label, ms_, y in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=100)
    parser.add_argument("--models", default="fopdt,reheater")
    args = parser.parse_args()
    warnings.simplefilter("ignore", fmu_description.FmuWarning)
    if native.load() is None:
        print("the compiled loop is not available: (b) runs the Python loop")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        exe = build_baseline(work)
        rows = []
        for name in args.models.split(","):
            if name in {m["name"] for m in models.list_models()}:
                rows += bench_model(name, args.repeats, exe, work)
    print(f"\n{N}-step closed-loop run (h = {H:g} s) after a {N_INIT}-step initialisation\n")
    head = f"{'model':<9} {'master loop':<50} {'ms/run':>8} {'us/step':>8} {'x C':>7}  y(end)"
    print(head)
    print("-" * len(head))
    for name, label, ms, c_ms, y in rows:
        print(f"{name:<9} {label:<50} {ms:8.2f} {1e3 * ms / N:8.2f} {ms / c_ms:7.2f}  {y:.9f}")
    print("\n(d) has no controller; y(end) of (a), (b), (c), (e) agree when the loops are equal.")


if __name__ == "__main__":
    main()
