"""Wall time of `python -m assessment run` with 1 and 2 worker processes.

Prints the whole command's time, its scenarios phase and its summary phase (as the command
reports them: the summary is the cross-check, the robust search, the holdout, the
falsification and the refinements, all sent over the same workers), the speed-up of each, and
the whole run against its scenarios phase; and checks that every worker count wrote the same
results.json and scenarios.csv. Usage:
`python bench/bench_workers.py [CONFIG.json] [--scenarios N] [--workers 1 2] [--repeat R]`
(with R > 1 the runs alternate between the worker counts and the medians are compared). It also
measures how plain CPU work scales on the machine at the time, before and after: a machine that
shares its cores gives less than 2x to anything.

Beside the wall times it prints the CPU time of each run (the command and its worker
processes) and the simulations it ran, counted in every process: the open-loop runs (steady
states, step tests) and the closed-loop runs, each with its simulated steps (a run stopped
early counts the steps it ran), so a change that saves work shows it on a loaded machine too.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _spin(n: int) -> int:
    total = 0
    for i in range(n):
        total += i * i % 7
    return total


def machine_scaling(processes: int, *, tasks: int = 16, size: int = 1_500_000) -> float:
    """How much faster plain CPU work (no I/O, no shared state) runs in ``processes`` processes
    than in one, on this machine now: the ceiling any speed-up of the command can reach."""
    from multiprocessing import get_context

    walls = []
    for n in (1, processes):
        with get_context("fork").Pool(n) as pool:
            t0 = time.perf_counter()
            pool.map(_spin, [size] * tasks, chunksize=1)
            walls.append(time.perf_counter() - t0)
    return walls[0] / walls[1]


#: What the simulation counters count, in the order of their slots.
COUNTED = ("open-loop runs", "open-loop steps", "closed-loop runs", "closed-loop steps")


def _counting_child(argv: list[str]) -> None:
    """`python -m assessment run ARGV` in this process with every simulation counted (the
    worker processes are forked from it and share the counters), then the counts on stdout."""
    from multiprocessing import Array

    from assessment import cli
    from assessment.advice.progress import TrackedMap
    from assessment.loop import cosim

    counts = Array("q", len(COUNTED))
    open_loop, closed_loop = cosim.run_open_loop, cosim.simulate

    def add(slot: int, steps: int) -> None:
        with counts.get_lock():
            counts[slot] += 1
            counts[slot + 1] += steps

    def counted_open_loop(*args, **kwargs):
        traj = open_loop(*args, **kwargs)
        add(0, len(traj.t) - 1)
        return traj

    def counted_closed_loop(*args, **kwargs):
        traj = closed_loop(*args, **kwargs)
        add(2, len(traj.t) - 1 if traj.abandoned is None else int(traj.abandoned[1]))
        return traj

    cosim.run_open_loop, cosim.simulate = counted_open_loop, counted_closed_loop
    # The summary's batches run one at a time: what the counters gain during one belongs to
    # the stage that sent it.
    stages: dict[str, list[int]] = {}
    tracked_call = TrackedMap.__call__

    def counted_batch(self, fn, *iterables):
        before = counts[:]
        try:
            return tracked_call(self, fn, *iterables)
        finally:
            gained = [a - b for a, b in zip(counts[:], before, strict=True)]
            total = stages.setdefault(self._stage, [0] * len(COUNTED))
            total[:] = [a + b for a, b in zip(total, gained, strict=True)]

    TrackedMap.__call__ = counted_batch
    code = cli.main(["run", *argv])
    print("simulations: " + json.dumps(dict(zip(COUNTED, counts[:], strict=True))), flush=True)
    print("stage simulations: " + json.dumps(stages), flush=True)
    sys.exit(code)


def _run(cfg: Path, out: Path, n: int, cwd: Path, env: dict) -> tuple[str, float, dict]:
    """`python -m assessment run` of ``cfg`` into ``out`` on ``n`` worker processes, its
    simulations counted: (stdout, CPU s of the command and its workers, the counts)."""
    command = [sys.executable, str(Path(__file__).resolve()), "--count-child", str(cfg)]
    command += ["--out", str(out), "--workers", str(n), "--quiet"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(command, check=True, cwd=cwd, env=env, stdout=subprocess.PIPE, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    found = re.search(r"^simulations: (.*)$", done.stdout, re.M)
    counts = json.loads(found.group(1)) if found else {}
    found = re.search(r"^stage simulations: (.*)$", done.stdout, re.M)
    counts["stages"] = json.loads(found.group(1)) if found else {}
    return done.stdout, cpu, counts


def _phases(stdout: str) -> tuple[float, float]:
    """(scenarios s, summary s) of the command's 'wall time:' line."""
    found = re.search(r"wall time: scenarios ([0-9.]+) s, summary ([0-9.]+) s", stdout)
    if found is None:
        raise SystemExit(f"the command printed no wall time line:\n{stdout}")
    return float(found.group(1)), float(found.group(2))


def _print_work(workers, cpus, counts, stage_lines) -> None:
    """CPU time and simulations of each worker count, and the summary's stages."""
    print(f"{'workers':>7} {'CPU s':>8} " + " ".join(f"{c:>18}" for c in COUNTED))
    for n in workers:
        c = counts.get(n, {})
        print(
            f"{n:>7} {statistics.median(cpus[n]):>8.1f} "
            + " ".join(f"{c.get(k, 0):>18,}" for k in COUNTED)
        )
    for n, line in stage_lines.items():
        print(f"{n} worker(s), last run's {line}")
    for n in workers:
        print(
            f"{n} worker(s), the summary's simulations by stage (open-loop runs, closed-loop runs):"
        )
        for name, c in sorted(counts[n]["stages"].items(), key=lambda kv: -kv[1][1] - kv[1][3]):
            print(f"  {name}: {c[0]:,} open ({c[1]:,} steps), {c[2]:,} closed ({c[3]:,} steps)")


def main() -> None:
    if sys.argv[1:2] == ["--count-child"]:
        _counting_child(sys.argv[2:])
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "config", nargs="?", type=Path, default=ROOT / "examples" / "reheater-pump-loop.json"
    )
    ap.add_argument("--scenarios", type=int, default=None)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=1, help="runs per worker count (default 1)")
    ap.add_argument("--keep", type=Path, default=None, help="copy the last outputs here")
    args = ap.parse_args()
    config = json.loads(args.config.read_text())
    if args.scenarios:
        config.setdefault("doe", {})["n_scenarios"] = args.scenarios
    ceiling_before = machine_scaling(max(args.workers))
    walls: dict[int, list[float]] = {n: [] for n in args.workers}
    phases: dict[int, list[tuple[float, float]]] = {n: [] for n in args.workers}
    cpus: dict[int, list[float]] = {n: [] for n in args.workers}
    counts: dict[int, dict] = {}
    stage_lines: dict[int, str] = {}
    outputs: dict[int, tuple[dict, str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "config.json"
        # keep relative paths of the original config valid
        cfg.write_text(json.dumps(config))
        env = {**os.environ, "PYTHONWARNINGS": "ignore"}
        for _ in range(args.repeat):
            for n in args.workers:
                out = Path(tmp) / f"out{n}"
                t0 = time.perf_counter()
                stdout, cpu, counts[n] = _run(cfg, out, n, args.config.resolve().parent, env)
                walls[n].append(time.perf_counter() - t0)
                cpus[n].append(cpu)
                phases[n].append(_phases(stdout))
                stage_lines[n] = next(
                    (ln for ln in stdout.splitlines() if ln.startswith("summary stages:")), ""
                )
                outputs[n] = (
                    json.loads((out / "results.json").read_text()),
                    (out / "scenarios.csv").read_text(),
                )
                if args.keep is not None:
                    shutil.copytree(out, args.keep / f"workers{n}", dirs_exist_ok=True)
    print(
        f"config: {args.config}  scenarios: {config['doe'].get('n_scenarios', 20)}  cores: {os.cpu_count()}"
    )
    first = statistics.median(walls[args.workers[0]])
    first_summary = statistics.median(s for _, s in phases[args.workers[0]])
    print(
        f"{'workers':>7} {'wall s':>8} {'speed-up':>9} {'scenarios s':>12} {'summary s':>10} "
        f"{'summary speed-up':>17} {'wall / scenarios':>17}" + ("  runs" if args.repeat > 1 else "")
    )
    for n, runs in walls.items():
        wall = statistics.median(runs)
        scen = statistics.median(p for p, _ in phases[n])
        summ = statistics.median(s for _, s in phases[n])
        line = (
            f"{n:>7} {wall:>8.2f} {first / wall:>8.2f}x {scen:>12.2f} {summ:>10.2f} "
            f"{first_summary / summ:>16.2f}x {wall / scen:>16.2f}x"
        )
        if args.repeat > 1:
            line += "  " + " ".join(f"{w:.2f}" for w in runs)
        print(line)
    _print_work(args.workers, cpus, counts, stage_lines)
    ceiling = (ceiling_before + machine_scaling(max(args.workers))) / 2
    print(
        f"plain CPU work in {max(args.workers)} processes on this machine, before and after: "
        f"{ceiling:.2f}x (the ceiling)"
    )
    same = all(outputs[n] == outputs[args.workers[0]] for n in args.workers)
    print(f"same results.json and scenarios.csv for every worker count: {'yes' if same else 'NO'}")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
