"""Wall time of `python -m assessment run` with 1 and 2 worker processes.

Prints the whole command's time and the speed-up. Usage:
`python bench/bench_workers.py [CONFIG.json] [--scenarios N] [--workers 1 2]`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "config", nargs="?", type=Path, default=ROOT / "examples" / "reheater-pump-loop.json"
    )
    ap.add_argument("--scenarios", type=int, default=None)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    config = json.loads(args.config.read_text())
    if args.scenarios:
        config.setdefault("doe", {})["n_scenarios"] = args.scenarios
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "config.json"
        # keep relative paths of the original config valid
        cfg.write_text(json.dumps(config))
        env = {**os.environ, "PYTHONWARNINGS": "ignore"}
        for n in args.workers:
            out = Path(tmp) / f"out{n}"
            t0 = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "assessment",
                    "run",
                    str(cfg),
                    "--out",
                    str(out),
                    "--workers",
                    str(n),
                    "--quiet",
                ],
                check=True,
                cwd=args.config.resolve().parent,
                env=env,
                stdout=subprocess.DEVNULL,
            )
            rows.append((n, time.perf_counter() - t0))
    print(
        f"config: {args.config}  scenarios: {config['doe'].get('n_scenarios', 20)}  cores: {os.cpu_count()}"
    )
    print(f"{'workers':>7} {'wall s':>8} {'speed-up':>9}")
    for n, wall in rows:
        print(f"{n:>7} {wall:>8.2f} {rows[0][1] / wall:>8.2f}x")


if __name__ == "__main__":
    main()
