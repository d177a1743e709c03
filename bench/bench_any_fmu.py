"""The verdicts of `python -m assessment run` on the test FMUs of tests/fmus that mimic other
tools' exports (model exchange by the state machine, an unsteady start at the output's limit,
a plant that does not respond, numbered log categories, a declared stop time, a derivative
evaluation that fails on long trial steps): per case the exit code, the scenarios' verdicts
and the first message, as a table.

    .venv/bin/python bench/bench_any_fmu.py [--repo PATH] [--only NAME ...]

--repo runs another checkout's CLI (its own .venv) on the same FMUs, built here, e.g. to
compare with the main branch. Each run is bounded by --timeout s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.fmus import build_test_fmu  # noqa: E402

SIM = {"time": 600.0, "initialization_time": 300.0, "step": 1.0}
FAST = {"holdout": {"n_points": 4}}


def _loop(fmu: Path, y: str, u: str, r0, r1, *, kp, ti, action="direct", **system) -> dict:
    return {
        "name": fmu.stem,
        "system": {"fmu": str(fmu), "y": y, "u": u, **system},
        "controller": {"type": "pid", "kp": kp, "ti": ti, "action": action},
        "doe": {
            "n_scenarios": 2,
            "seed": 3,
            "setpoint": {
                "function": "step",
                "initial": {"min": r0[0], "max": r0[1]},
                "final": {"min": r1[0], "max": r1[1]},
            },
        },
        "simulation": {**SIM, "reference": {"max_evaluations": 12}},
        "suggestion": FAST,
    }


def cases(out: Path) -> dict[str, dict]:
    def fmu(name: str, version: str = "2.0") -> Path:
        return build_test_fmu(name, out, fmi_version=version)

    c: dict[str, dict] = {}
    for v in ("2.0", "3.0"):
        tag = v[0]
        c[f"feedthrough ME fmi{tag}"] = _loop(
            fmu("feedthrough", v), "y", "u", (292, 294), (295, 297), kp=2.0, ti=5.0, fmi_type="me"
        )
        c[f"stages ME fmi{tag}"] = _loop(
            fmu("stages", v), "y", "u", (292, 293), (294, 296), kp=10.0, ti=60.0, fmi_type="me"
        )
    tank = fmu("tank")
    drift = _loop(
        tank, "level", "u", (2.6, 2.7), (2.8, 2.9), kp=20.0, ti=300.0, action="reverse",
        parameters={"steady_start": 0, "h_start": 2.5},
    )  # fmt: skip
    drift["controller"].update(u_min=30.0)
    c["tank unsteady at u_min"] = drift
    over = _loop(
        fmu("overwrite"), "y", "u_ove", (292, 294), (295, 297), kp=5.0, ti=200.0,
        parameters={"leak": 1e-7},
    )  # fmt: skip
    c["overwrite off, leak 1e-7"] = over
    levels = _loop(
        fmu("levels"), "level", "u", (1.0, 1.2), (1.3, 1.5), kp=20.0, ti=300.0,
        action="reverse", parameters={"h_max": 1.25},
    )  # fmt: skip
    c["levels overflow"] = levels
    stop = _loop(fmu("stopping"), "y", "u", (292, 294), (295, 297), kp=5.0, ti=200.0)
    c["stop time 1200 s"] = stop
    c["medium ME"] = _loop(
        fmu("medium"), "y", "u", (2.2, 2.4), (1.4, 1.6), kp=50.0, ti=60.0, action="reverse",
        fmi_type="me",
    )  # fmt: skip
    return c


def run_case(repo: Path, config: dict, work: Path, timeout: float) -> dict:
    cfg = work / "config.json"
    cfg.write_text(json.dumps(config))
    out = work / "out"
    python = repo / ".venv" / "bin" / "python"
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            [str(python), "-m", "assessment", "run", str(cfg), "--out", str(out), "--quiet"],
            cwd=repo, capture_output=True, text=True, timeout=timeout,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        return {"code": "timeout", "verdicts": "", "message": f"over {timeout:g} s", "s": timeout}
    seconds = time.perf_counter() - t0
    verdicts, message = "", ""
    results = out / "results.json"
    if results.is_file():
        doc = json.loads(results.read_text())
        parts = []
        for s in doc["scenarios"]:
            if s["status"] != "ok":
                parts.append(s["status"])
                message = message or (s.get("error") or {}).get("message", "")
            elif s.get("feasible") is False:
                parts.append("infeasible")
                message = message or (s.get("infeasible_reason") or "")
            else:
                parts.append(f"eta {s.get('eta'):.3g}" if s.get("eta") is not None else "ok")
        verdicts = ", ".join(parts)
        holdout = ((doc.get("summary") or {}).get("suggestion") or {}).get("holdout")
        if holdout:
            verdicts += f"; holdout {json.dumps(holdout)[:80]}"
    err_lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    if not message and err_lines:
        message = err_lines[-1]
    return {
        "code": proc.returncode,
        "verdicts": verdicts,
        "message": message,
        "s": seconds,
        "stderr_lines": len(err_lines),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, default=ROOT)
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--width", type=int, default=300, help="characters of the message shown")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="anyfmu-") as tmp:
        tmp = Path(tmp)
        todo = cases(tmp / "fmus")
        print(f"repo: {args.repo}")
        print(f"{'case':28} {'exit':>5} {'s':>6} {'stderr':>6}  verdicts | message")
        for name, config in todo.items():
            if args.only and not any(o in name for o in args.only):
                continue
            work = tmp / name.replace(" ", "_")
            work.mkdir()
            r = run_case(args.repo, config, work, args.timeout)
            print(
                f"{name:28} {r['code']!s:>5} {r['s']:6.1f} {r.get('stderr_lines', 0):6}  "
                f"{r['verdicts']} | {r['message'][: args.width]}",
                flush=True,
            )


if __name__ == "__main__":
    main()
