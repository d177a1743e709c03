"""Cost of one closed-loop model-exchange run against fmpy's simulate_fmu of the same FMU.

    .venv/bin/python bench/bench_me.py [--repeats N] [--models fopdt,reheater] [--steps N]

For each bundled model (both carry model exchange): the system at its steady state after a
600 s initialisation, then N communication steps of 1 s.
  (a) fmpy.simulate_fmu, model exchange, CVode, output interval 1 s, the FMU extracted
      beforehand, u held at the steady output (the plant does not move: nearly no work for
      the solver), at fmpy's default relative tolerance 1e-5 and at the engine's 1e-8;
  (c) the same with the u series of (b) as a held input table (a jump at every step);
  (b) cosim.simulate() with the built-in PID in closed loop.
Target (issue 11): (b) <= 1.5 x fmpy's simulate_fmu at the same tolerance. Prints a table of
medians; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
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

import models  # noqa: E402
from assessment.fmi import fmu, fmu_description  # noqa: E402
from assessment.loop import cosim  # noqa: E402
from assessment.loop.controllers import PidController  # noqa: E402

H, N_INIT = 1.0, 600

CASES = {
    "fopdt": dict(
        u="u",
        y="y",
        params={"K": 0.5, "T": 120.0, "L": 20.0, "y_offset": 288.15},
        y_init=292.0,
        r=294.0,
        kp=1.0,
        ti=400.0,
    ),
    "reheater": dict(
        u="pump_speed", y="T_air_out", params={}, y_init=294.15, r=297.15, kp=11.25, ti=300.0
    ),
}


def timed(fn, repeats: int) -> float:
    """Median wall time of fn() in ms."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def bench_model(name: str, steps: int, repeats: int, work: Path) -> list[tuple[str, float]]:
    path = models.fmu_path(name)
    unzip = Path(fmpy.extract(str(path), unzipdir=str(work / name)))
    rows = []
    for tol in (1e-5, 1e-8):
        rows += bench_tolerance(name, path, unzip, tol, steps, repeats)
    return rows


def bench_tolerance(
    name: str, path: Path, unzip: Path, tol: float, steps: int, repeats: int
) -> list[tuple[str, float]]:
    case = CASES[name]
    md = fmpy.read_model_description(str(unzip), validate=False)
    info = fmu_description.describe_model(path)
    system = fmu.open_system(path, fmi_type="me", parameters=case["params"])
    system.me_tolerance = tol
    plant = system.bind(y=case["y"], u=case["u"])
    start = cosim.find_steady_state(
        plant,
        y_target=case["y_init"],
        u_min=0.0,
        u_max=100.0,
        action="direct",
        t_end=N_INIT * H,
        h=H,
    )
    r = np.full(steps + 1, case["r"])

    def closed_loop():
        pid = PidController(case["kp"], case["ti"], 0.0, h=H)
        return cosim.simulate(plant, pid, t0=N_INIT * H, n_steps=steps, h=H, r=r, start=start)

    # Every other float input at its start value, as the engine holds them.
    others = {
        v.name: float(v.start)
        for v in info.inputs
        if v.is_float and v.start is not None and v.name != case["u"]
    }
    names = [case["u"], *others]

    def table(times: np.ndarray, u: np.ndarray) -> np.ndarray:
        rows = np.empty(len(times), dtype=[("time", float)] + [(k, float) for k in names])
        rows["time"], rows[case["u"]] = times, u
        for k, v in others.items():
            rows[k] = v
        return rows

    def fmpy_run(signals: np.ndarray) -> None:
        simulate_fmu(
            str(unzip),
            model_description=md,
            fmi_type="ModelExchange",
            solver="CVode",
            relative_tolerance=tol,
            start_time=0.0,
            stop_time=float(steps),
            output_interval=H,
            start_values={**case["params"], case["u"]: start.u},
            input=signals,
            output=[case["y"]],
        )

    held = table(np.array([0.0, float(steps)]), np.full(2, start.u))
    # the closed loop's u held over each step: a jump (a time event, where fmpy restarts
    # CVode) at every communication point
    u = closed_loop().u
    same = table(np.repeat(np.arange(steps + 1, dtype=float) * H, 2)[1:-1], np.repeat(u[:-1], 2))
    a = timed(lambda: fmpy_run(held), repeats)
    c = timed(lambda: fmpy_run(same), repeats)
    b = timed(closed_loop, repeats)
    return [
        (f"(a) fmpy simulate_fmu, u held constant, rtol {tol:g}", a),
        (f"(c) fmpy simulate_fmu, the closed loop's u as input, rtol {tol:g}", c),
        (
            f"(b) cosim.simulate, closed loop, rtol {tol:g} ({b / a:.2f} x (a), {b / c:.2f} x (c))",
            b,
        ),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--models", default="fopdt,reheater")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.models.split(","):
            print(f"\n{name}: {args.steps} steps of {H:g} s, median of {args.repeats} runs")
            print(f"{'what':<72} {'ms':>9}")
            for label, ms in bench_model(name, args.steps, args.repeats, Path(tmp)):
                print(f"{label:<72} {ms:9.1f}")


if __name__ == "__main__":
    main()
