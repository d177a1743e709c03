"""Calibration: every simulation and the wall time of the whole default ``calibrate``
against differential evolution with scipy's defaults on the same objective, side by side in
one run, on the synthetic reheater problem.

The problem (``assessment.measured.synthetic``): the bundled reheater with four parameters changed
(V_flow_max, Q_nom, tau_air_sensor, UA_pipe), two days of varying inputs at 60 s, noise of
0.1 K and 1 % flow, gaps and the end of DST in the trend. All four tuners are fitted at once in
one class on day 1 against the flow, the air outlet and the forward temperature; day 2
validates. The default arm is ``calibrate`` as a user gets it (screening from the fit's first
Jacobian, least squares, the uncertainty from its last Jacobian, the NRMSE at the start, on
the calibration and on the validation data); the other arm is the same ``calibrate`` with
``method="differential_evolution"`` and no screening, as AixCaliBuHA's default calibration
runs (scipy's differential evolution, popsize 15, tol 0.01, polish), capped at --de-cap
simulations. AixCaliBuHA itself drives the FMU through its own simulation layer, not this
objective; scipy's differential evolution on the same objective stands in for it here. Both
arms count every simulation of the FMU (``simulations`` in the result, one per run over a set
of intervals; ``segment_runs`` counts the gap-free segments). "Reached" is the first
simulation whose best objective (weighted sum of the goals' NRMSE) is within --within (default
1 %) of the objective of the true parameters, the noise floor.

Also: the time of one simulation of a day through the engine's loop against a plain Python
loop over fmpy's FMU2Slave (setReal, doStep, getReal) on the same FMU and inputs; and the
screening of the four tuners on day 1 from their start values (Morris with --trajectories paths
and one-at-a-time): simulations, wall time and the ranking by mu* with sigma.

With ``--aixcalibuha PYTHON`` (an interpreter of a venv with ``aixcalibuha`` installed,
``python -m venv /tmp/aix && /tmp/aix/bin/pip install aixcalibuha``) AixCaliBuHA's own default
calibration runs the same case too (``bench/aixcalibuha_arm.py``: the FMU through ebcpy's
FMU_API over day 1, the NRMSE of each goal over the same scored stretches, scipy's
differential evolution with AixCaliBuHA's defaults); its final values are scored with this
objective and on day 2.

    python bench/bench_calibration.py [--hours 48] [--de-cap 2000] [--skip-de] [--skip-fit]
        [--aixcalibuha /tmp/aix/bin/python]

Prints a table; asserts nothing.
"""

from __future__ import annotations

import argparse
import copy
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from assessment.measured.calibration import Objective, Simulator, calibrate, screen  # noqa: E402
from assessment.measured.calibration_config import load_calibration  # noqa: E402
from assessment.measured.synthetic import FIXED, reheater_problem  # noqa: E402


def one_class(problem: dict) -> dict:
    """The problem's config with its four tuners in one class on day 1, screening as the
    default has it."""
    config = copy.deepcopy(problem["config"])
    day = config["classes"][0]["stop"]
    config["classes"] = [{"name": "all tuners", "start": 0.0, "stop": day}]
    return config


def reached(trace: list, target: float) -> tuple[int | None, float | None]:
    for evaluations, seconds, best in trace:
        if best <= target:
            return evaluations, seconds
    return None, None


def plain_fmpy_day(setup, inputs: dict, values: dict, n: int) -> float:
    """Seconds of one run of n steps through fmpy's FMU2Slave."""
    md = read_model_description(str(setup.fmu_path))
    unzip = extract(str(setup.fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="plain",
    )
    slave.instantiate()
    names = list(inputs)
    u = np.column_stack([inputs[k] for k in names])
    in_vr = [vr[k] for k in names]
    out_vr = [vr[g.simulated] for g in setup.goals]
    h = setup.series.step
    started = time.perf_counter()
    slave.setupExperiment(startTime=0.0)
    params = {**FIXED, **values}
    slave.setReal([vr[k] for k in params], [float(v) for v in params.values()])
    slave.enterInitializationMode()
    slave.setReal(in_vr, u[0].tolist())
    slave.exitInitializationMode()
    for k in range(n):
        slave.setReal(in_vr, u[k].tolist())
        slave.doStep(k * h, h)
        slave.getReal(out_vr)
    seconds = time.perf_counter() - started
    slave.terminate()
    slave.freeInstance()
    return seconds


def engine_day(setup, inputs: dict, values: dict, n: int) -> float:
    t = setup.series.step * np.arange(len(next(iter(inputs.values()))))
    outputs = [g.simulated for g in setup.goals]
    sim = Simulator(setup.fmu_path, t=t, inputs=inputs, outputs=outputs, fixed=FIXED)
    started = time.perf_counter()
    sim.run(values, 0, n + 1)
    return time.perf_counter() - started


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=48.0)
    ap.add_argument("--de-cap", type=int, default=2000, help="simulations of the DE arm at most")
    ap.add_argument("--within", type=float, default=0.01)
    ap.add_argument("--skip-de", action="store_true")
    ap.add_argument("--skip-fit", action="store_true", help="only the one-run time and screening")
    ap.add_argument("--trajectories", type=int, default=10, help="Morris paths of the screening")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--aixcalibuha", help="python of a venv with aixcalibuha installed")
    ap.add_argument("--aix-maxiter", type=int, help="cap AixCaliBuHA's generations (default: its)")
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="bench_calibration_"))
    problem = reheater_problem(folder, hours=args.hours, seed=args.seed)
    setup = load_calibration(one_class(problem))
    cls = setup.classes[0]
    truth_obj = Objective(Simulator.from_setup(setup), setup, [(cls.start, cls.stop)], setup.goals)
    floor = truth_obj.objective(truth_obj.nrmse(truth_obj.simulate(problem["true"])))
    target = floor * (1.0 + args.within)
    print(
        f"problem: {args.hours:g} h at 60 s, 4 tuners, day 1 fitted; objective of the true "
        f"parameters {floor:.6f}, target {target:.6f}"
    )

    u = problem["inputs"]
    n_day = int(round(min(24.0, args.hours / 2) * 3600.0 / setup.series.step))
    plain = statistics.median(plain_fmpy_day(setup, u, problem["true"], n_day) for _ in range(3))
    ours = statistics.median(engine_day(setup, u, problem["true"], n_day) for _ in range(3))
    print(f"one simulation of {n_day} steps: engine {ours:.3f} s, plain fmpy loop {plain:.3f} s")

    screening_table(setup, args)
    if args.skip_fit:
        return
    fit_table(setup, problem, target, args)


def aixcalibuha_row(setup, problem, args) -> dict:
    """AixCaliBuHA's default calibration of day 1 in its own environment (module doc)."""
    cls = setup.classes[0]
    obj = Objective(Simulator.from_setup(setup), setup, [(cls.start, cls.stop)], setup.goals)
    s = setup.series
    t0 = float(s.t[0])
    n = int(np.searchsorted(s.t, cls.stop + 1e-6))

    def listed(values) -> list:
        return [float(v) if np.isfinite(v) else None for v in values[:n]]

    case = {
        "fmu": str(setup.fmu_path),
        "fixed": setup.fixed,
        "step": s.step,
        "tuners": [
            {"name": t.name, "low": t.low, "high": t.high, "start": t.start} for t in setup.tuners
        ],
        "goals": [{"name": g.name, "simulated": g.simulated} for g in setup.goals],
        "t": (s.t[:n] - t0).tolist(),
        "inputs": {var: listed(s.values[p]) for var, p in setup.inputs.items()},
        "measured": {g.name: listed(s.values[g.measured]) for g in setup.goals},
        "start": 0.0,
        "stop": float(s.t[n - 1] - t0),
        "intervals": [[float(s.t[f] - t0), float(s.t[i1 - 1] - t0)] for _, i1, f in obj.segments],
    }
    folder = Path(tempfile.mkdtemp(prefix="bench_aixcalibuha_"))
    (folder / "case.json").write_text(json.dumps(case), encoding="utf-8")
    command = [args.aixcalibuha, str(ROOT / "bench" / "aixcalibuha_arm.py")]
    command += [str(folder / "case.json"), str(folder / "work")]
    if args.aix_maxiter:
        command.append(str(args.aix_maxiter))
    started, before = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    total, after = time.perf_counter() - started, resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode != 0:
        raise SystemExit(f"the AixCaliBuHA arm failed:\n{done.stderr[-3000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    values = out["values"]
    scored = obj.objective(obj.nrmse(obj.simulate(values)))
    validation = Objective(Simulator.from_setup(setup), setup, [setup.validation], setup.goals)
    return {
        "label": "AixCaliBuHA default (its differential evolution, own simulation layer)",
        "total": out["simulations"],
        "segments": out["simulations"],
        "wall": out["wall"],
        "process_wall": total,
        "cpu": cpu,
        "screening": 0,
        "fit": out["simulations"],
        "uncertainty": 0,
        "hit": None,
        "t_hit": None,
        "objective": scored,
        "validation": validation.nrmse(validation.simulate(values)),
        "errors": {k: 100 * (v / problem["true"][k] - 1) for k, v in values.items()},
        "message": f"whole process {total:.1f} s wall (CPU: the process's, start-up included)",
    }


def screening_table(setup, args) -> None:
    cls = setup.classes[0]
    print()
    print("| screening | simulations | wall s | ranking: tuner mu* (sigma), NRMSE per range |")
    print("|---|---|---|---|")
    methods = [
        {"method": "jacobian"},
        {"method": "morris", "trajectories": args.trajectories, "levels": 4, "seed": args.seed},
        {"method": "one_at_a_time"},
    ]
    for options in methods:
        sim = Simulator.from_setup(setup)
        obj = Objective(sim, setup, [(cls.start, cls.stop)], setup.goals, setup.tuners)
        starts = {t.name: t.start for t in setup.tuners}
        started = time.perf_counter()
        out = screen(obj, starts, options)
        seconds = time.perf_counter() - started
        ranking = ", ".join(
            f"{r['rank']}. {r['name']} {r['mu_star']:.3g}"
            + ("" if r["sigma"] is None else f" ({r['sigma']:.2g})")
            for r in out["tuners"]
        )
        label = options["method"] + (
            f" (r = {args.trajectories})" if options["method"] == "morris" else ""
        )
        print(f"| {label} | {out['simulations']} | {seconds:.1f} | {ranking} |")


def arm_row(label: str, setup, problem, target, options: dict, seed: int) -> dict:
    """One whole ``calibrate`` with ``options``: its simulations, wall and CPU seconds."""
    started, cpu = time.perf_counter(), time.process_time()
    result = calibrate(setup, seed=seed, **options)
    total, cpu = time.perf_counter() - started, time.process_time() - cpu
    stage = result["stages"][0]
    n_hit, t_hit = reached(stage["trace"], target)
    values = {n: p["value"] for n, p in result["parameters"].items()}
    return {
        "label": label,
        "total": result["simulations"],
        "segments": result["segment_runs"],
        "wall": total,
        "cpu": cpu,
        "screening": stage["screening"]["simulations"] if stage["screening"] else 0,
        "fit": stage["fit_evaluations"],
        "uncertainty": stage["uncertainty"]["simulations"],
        "hit": n_hit,
        "t_hit": t_hit,
        "objective": stage["objective"],
        "validation": result["nrmse"]["validation"],
        "errors": {n: 100 * (values[n] / problem["true"][n] - 1) for n in values},
        "message": stage["message"],
    }


def fit_table(setup, problem, target, args) -> None:
    """The default calibrate runs before, between and after the expensive arms (the machine
    is shared: its wall and CPU time are the medians of those runs, each listed)."""
    label = "default calibrate (least squares)"
    ours = [arm_row(label, setup, problem, target, {}, args.seed)]
    rows = []
    if not args.skip_de:
        no_screening = load_calibration({**setup.data, "screening": False})
        de = {"method": "differential_evolution", "max_evaluations": args.de_cap}
        name = "differential evolution (scipy defaults)"
        rows.append(arm_row(name, no_screening, problem, target, de, args.seed))
        ours.append(arm_row(label, setup, problem, target, {}, args.seed))
    if args.aixcalibuha:
        rows.append(aixcalibuha_row(setup, problem, args))
        ours.append(arm_row(label, setup, problem, target, {}, args.seed))
    first = dict(ours[0])
    first["wall"] = statistics.median(r["wall"] for r in ours)
    first["cpu"] = statistics.median(r["cpu"] for r in ours)
    runs = ", ".join(f"{r['wall']:.1f}" for r in ours)
    first["message"] += f" (median of {len(ours)} runs: {runs} s)"
    rows.insert(0, first)
    print()
    print(
        "| method | simulations, all | segment runs | wall s, all | CPU s, all | screening | fit | "
        "uncertainty | fit sims to target | fit wall s to target | final objective | "
        "validation NRMSE (flow, air out, forward) | parameter errors % | stop |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        err = ", ".join(f"{k} {v:+.2f}" for k, v in r["errors"].items())
        vals = ", ".join(f"{v:.5f}" for v in r["validation"].values())
        hit = r["hit"] if r["hit"] is not None else "not reached"
        t_hit = f"{r['t_hit']:.1f}" if r["t_hit"] is not None else "-"
        print(
            f"| {r['label']} | {r['total']} | {r['segments']} | {r['wall']:.1f} | {r['cpu']:.1f} | "
            f"{r['screening']} | {r['fit']} | {r['uncertainty']} | {hit} | {t_hit} | "
            f"{r['objective']:.6f} | {vals} | {err} | {r['message']} |"
        )
    for other in rows[1:]:
        print(
            f"\n{other['label']} / default calibrate, whole runs: "
            f"{other['total'] / rows[0]['total']:.1f}x simulations, "
            f"{other['wall'] / rows[0]['wall']:.1f}x wall time, "
            f"{other['cpu'] / rows[0]['cpu']:.1f}x CPU time "
            f"({other['wall'] / other['total']:.3f} s against "
            f"{rows[0]['wall'] / rows[0]['total']:.3f} s wall a simulation)"
        )
    if len(rows) >= 2 and not args.skip_de:
        ours, de = rows[:2]
        if ours["hit"] and de["hit"]:
            print(
                f"DE / default calibrate to the target: {de['hit'] / ours['hit']:.1f}x simulations, "
                f"{de['t_hit'] / ours['t_hit']:.1f}x wall time"
            )
    if not args.aixcalibuha:
        print(
            "(scipy's differential evolution on the same objective stands in for AixCaliBuHA's "
            "default calibration: give --aixcalibuha PYTHON to run AixCaliBuHA itself)"
        )


if __name__ == "__main__":
    main()
