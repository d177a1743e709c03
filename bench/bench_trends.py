"""Cost of importing a big trend: read_trend and resample of a ~60 MB BMS export; prints a
table of wall time, CPU time and peak memory (RSS) of a fresh process per case.

The trend is a German wide export (``;``, decimal comma, ``dd.mm.yyyy HH:MM:SS`` in
Europe/Berlin across the end of daylight saving time, degC and m3/h in the header, the valve
logged on change of value) of 9 points sampled every second, written once into the cache
folder; the case "long" reads three of its points as a long export
(``Zeit;Datenpunkt;Wert;Einheit``) of the same size. Each case runs in a child process, so its peak RSS is its own.

    .venv/bin/python bench/bench_trends.py [--mb 60] [--folder /tmp/loopcheck-bench]

To measure another checkout's reader, put it first on the path:
``PYTHONPATH=/path/to/checkout .venv/bin/python bench/bench_trends.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

START = datetime(2026, 10, 22, 0, 0, tzinfo=UTC)  # the end of DST (25 Oct) lies inside
HEADER = (
    "Zeit;Sollwert [°C];Zuluft [°C];Aussenluft [°C];Vorlauf [°C];Ruecklauf [°C];Pumpe [%];"
    "Ventil [%];Volumenstrom [m³/h];Luftmenge [m³/h]"
)
BYTES_PER_ROW = 69.5  # of the rows below, to size the file

CHILD = r"""
import json, sys, time
from assessment.measured.trends import read_trend, resample

def peak_mb():  # this process's high-water mark of resident memory (VmHWM)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0

base = peak_mb()
path, case = sys.argv[1], sys.argv[2]
if case == "long":
    wall, cpu = time.perf_counter(), time.process_time()
    trend = read_trend(path, timezone="Europe/Berlin")
    t = (time.perf_counter() - wall, time.process_time() - cpu)
    rows = sum(v[0].size for v in trend.points.values())
    print(json.dumps({"rows": rows, "read_wall": t[0], "read_cpu": t[1], "wall": t[0],
                      "cpu": t[1], "peak_mb": peak_mb(), "base_mb": base}))
    sys.exit(0)
targets = {"Sollwert": "K", "Zuluft": "K", "Aussenluft": "K", "Vorlauf": "K",
           "Ruecklauf": "K", "Volumenstrom": "m3/s", "Luftmenge": "m3/s"}
wall, cpu = time.perf_counter(), time.process_time()
trend = read_trend(path, timezone="Europe/Berlin", target_units=targets)
read_wall, read_cpu = time.perf_counter() - wall, time.process_time() - cpu
if case == "read+resample":
    resample(trend, step=60.0, max_gap=900.0, change_of_value=["Ventil"])
out = {
    "rows": int(trend.row_times.size),
    "read_wall": read_wall, "read_cpu": read_cpu,
    "wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu,
    "peak_mb": peak_mb(),
    "base_mb": base,
}
print(json.dumps(out))
"""


def local_stamps(n: int) -> list[str]:
    """dd.mm.yyyy HH:MM:SS in Europe/Berlin of START + k s, k < n (CEST, then CET)."""
    from zoneinfo import ZoneInfo

    zone = ZoneInfo("Europe/Berlin")
    out, day_text, day_key = [], "", None
    for k in range(n):
        t = START + timedelta(seconds=k)
        if k % 900 == 0 or day_key is None:
            offset = t.astimezone(zone).utcoffset()
        local = t + offset
        key = local.date()
        if key != day_key:
            day_key, day_text = key, local.strftime("%d.%m.%Y")
        out.append(f"{day_text} {local.hour:02d}:{local.minute:02d}:{local.second:02d}")
    return out


def write_trend(path: Path, megabytes: float) -> None:
    n = int(megabytes * 1e6 / BYTES_PER_ROW)
    rng = np.random.default_rng(0)
    k = np.arange(n)
    day = 2 * np.pi * k / 86400.0
    columns = [
        np.where((k // 3600) % 4 < 2, 21.0, 23.5),
        21.0 + 1.5 * np.sin(day) + rng.normal(0, 0.05, n),
        8.0 + 5.0 * np.sin(day - 1.0),
        60.0 + 3.0 * np.sin(2 * day),
        45.0 + 3.0 * np.sin(2 * day + 0.5),
        np.clip(50.0 + 30.0 * np.sin(k / 700.0), 0, 100),
        None,  # the valve, on change of value
        1.8 + 0.4 * np.sin(k / 900.0),
        5000.0 + 1500.0 * np.sin(k / 5000.0),
    ]
    valve = np.round(np.clip(40.0 + 35.0 * np.sin(k / 2400.0), 0, 100))
    changed = np.concatenate([[True], valve[1:] != valve[:-1]])
    texts = [
        np.char.replace(np.char.mod("%.2f", c), ".", ",") if c is not None else None
        for c in columns
    ]
    valve_text = np.where(changed, np.char.replace(np.char.mod("%.1f", valve), ".", ","), "")
    texts[6] = valve_text
    stamps = local_stamps(n)
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(HEADER + "\n")
        for i in range(n):
            f.write(stamps[i] + ";" + ";".join(str(c[i]) for c in texts) + "\n")


def write_long(path: Path, wide: Path, megabytes: float) -> None:
    """The first three points of the wide trend as a long German export
    (Zeit;Datenpunkt;Wert;Einheit), cut at the size."""
    with open(wide, encoding="utf-8") as src, open(path, "w", encoding="utf-8") as out:
        head = next(src).rstrip("\n").split(";")[1:4]
        names = [h.split(" [")[0] for h in head]
        units = [h.split(" [")[1].rstrip("]") for h in head]
        out.write("Zeit;Datenpunkt;Wert;Einheit\n")
        for line in src:
            cells = line.rstrip("\n").split(";")
            for name, unit, value in zip(names, units, cells[1:4], strict=True):
                out.write(f"{cells[0]};{name};{value};{unit}\n")
            if out.tell() > megabytes * 1e6:
                break


def run(path: Path, case: str) -> dict:
    env = dict(os.environ)
    done = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), case],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    if done.returncode != 0:
        raise SystemExit(done.stderr[-3000:])
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, default=60.0, help="size of the trend (MB)")
    parser.add_argument("--folder", default="/tmp/loopcheck-bench")
    args = parser.parse_args()
    folder = Path(args.folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"trend_de_{args.mb:g}MB.csv"
    if not path.exists():
        write_trend(path, args.mb)
    long = folder / f"trend_de_long_{args.mb:g}MB.csv"
    if not long.exists():
        write_long(long, path, args.mb)
    size = path.stat().st_size / 1e6
    print(
        f"trend: {path} ({size:.1f} MB), long layout: {long} ({long.stat().st_size / 1e6:.1f} MB)"
    )
    print(
        f"{'case':<16} {'rows':>9} {'read s':>8} {'read cpu':>9} {'total s':>8} "
        f"{'total cpu':>10} {'peak RSS MB':>12} {'imports MB':>11}"
    )
    for case in ("read", "read+resample", "long"):
        r = run(long if case == "long" else path, case)
        print(
            f"{case:<16} {r['rows']:>9} {r['read_wall']:>8.2f} {r['read_cpu']:>9.2f} "
            f"{r['wall']:>8.2f} {r['cpu']:>10.2f} {r['peak_mb']:>12.0f} {r['base_mb']:>11.0f}"
        )


if __name__ == "__main__":
    main()
