"""Synthetic trends of a building's loops in normal operation, with a known character.

A heating loop: a first-order plant with dead time (gain 0.2 K/%, time constant 900 s, dead
time 120 s, 15 degC with the output at 0) under a discrete PI with clamping anti-windup, the
setpoint 21 degC by day (06:00-22:00) and 18 degC by night, a daily load of -2..-4 K and 0.05 K
of measurement noise, logged every ``step`` s. Its character:

    fine         Kp 8 %/K, Ti 900 s
    oscillating  Kp 40 %/K, Ti 150 s (a limit cycle between the output limits)
    saturated    as fine, with a load of -25 K by day, beyond what 100 % can hold
    sluggish     Kp 1 %/K, Ti 6000 s

Used by the loop-health bench and the web tests; each kind's figures are what the league
must tell apart, not a closed form.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

KINDS = {
    "fine": {"kp": 8.0, "ti": 900.0, "load": 0.0},
    "oscillating": {"kp": 40.0, "ti": 150.0, "load": 0.0},
    "saturated": {"kp": 8.0, "ti": 900.0, "load": -25.0},
    "sluggish": {"kp": 1.0, "ti": 6000.0, "load": 0.0},
}


def simulate(kind: str, *, days: float = 7.0, step: float = 60.0, seed: int = 0) -> dict:
    """t (s from the start), r, y (degC) and u (%) of one loop of ``kind`` (shapes (n,))."""
    p = KINDS[kind]
    rng = np.random.default_rng(seed)
    n = int(round(days * 86400.0 / step))
    t = np.arange(n) * step
    hour = (t / 3600.0) % 24.0
    day = (hour >= 6.0) & (hour < 22.0)
    r = np.where(day, 21.0, 18.0)
    load = -3.0 + math.copysign(1.0, 1.0) * np.sin(2 * np.pi * t / 86400.0) + p["load"] * day
    a = math.exp(-step / 900.0)
    delay = max(1, int(round(120.0 / step)))
    y = np.empty(n)
    u = np.zeros(n)
    y[0] = r[0]
    integral = (r[0] - 15.0 - load[0]) / 0.2 / p["kp"]  # start at the steady output
    for k in range(n):
        if k:
            ud = u[k - 1 - delay] if k - 1 - delay >= 0 else u[0]
            y[k] = a * y[k - 1] + (1 - a) * (15.0 + 0.2 * ud + load[k - 1])
        e = r[k] - y[k]
        raw = p["kp"] * (e + integral)
        u[k] = min(100.0, max(0.0, raw))
        if u[k] == raw or (raw > 100.0 and e < 0) or (raw < 0.0 and e > 0):
            integral += e * step / p["ti"]
    noisy = y + rng.normal(0.0, 0.05, n)
    return {"t": t, "r": r, "y": noisy, "u": u}


def write_csv(path: Path, signals: dict, *, points: dict, start: datetime | None = None) -> Path:
    """The signals as a BMS trend CSV: a time column (ISO 8601, UTC) and one column per point,
    named as ``points`` says ({"y": name, "u": name, "r": name})."""
    start = start or datetime(2026, 1, 5, tzinfo=UTC)
    t0 = start.timestamp()
    names = [points[k] for k in ("y", "u", "r")]
    lines = ["time," + ",".join(names)]
    y, u, r = signals["y"], signals["u"], signals["r"]
    for k, tk in enumerate(signals["t"]):
        stamp = datetime.fromtimestamp(t0 + float(tk), UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        lines.append(f"{stamp},{y[k]:.3f},{u[k]:.2f},{r[k]:.2f}")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path
