"""Cost of the KPIs on a trajectory of the optimiser's size; prints a table.

integral_kpi runs once per simulation of the reference optimisation (~150 per scenario), on
1800-3600 samples; compute_kpis once per finished run. Compared against numpy's trapezoid.

    .venv/bin/python bench/bench_kpi.py
"""

from __future__ import annotations

import timeit
from functools import partial

import numpy as np

from assessment.advice.kpi import KPI_NAMES, compute_kpis, integral_kpi


def trajectory(n: int) -> tuple[np.ndarray, ...]:
    t = 1800.0 + np.arange(n, dtype=float)
    tau = t - 1800.0
    y = 297.0 - 5.5 * np.exp(-tau / 200.0) * np.cos(tau / 90.0)
    r = np.full(n, 297.0)
    u = np.clip(60.0 + 30.0 * np.sin(tau / 50.0), 0.0, 100.0)
    return t, r, y, u


def per_call_us(func, repeat: int = 7, number: int = 2000) -> float:
    return min(timeit.repeat(func, repeat=repeat, number=number)) / number * 1e6


def cases(n: int) -> list[tuple[str, object, int]]:
    """(label, callable, calls per timing) for a trajectory of n samples."""
    t, r, y, u = trajectory(n)
    tau, e = t - 1800.0, r - y
    rows: list[tuple[str, object, int]] = [
        (f"integral_kpi({name!r})", partial(integral_kpi, name, tau, e), 2000) for name in KPI_NAMES
    ]
    rows.append(("np.trapezoid(tau*|e|, tau)", lambda: np.trapezoid(tau * np.abs(e), tau), 2000))
    rows.append(
        ("itae incl. window t - t_step", lambda: integral_kpi("itae", t - 1800.0, r - y), 2000)
    )
    rows.append(("compute_kpis (all 11)", partial(compute_kpis, t, r, y, u, t_step=1800.0), 200))
    return rows


def main() -> None:
    print(f"{'samples':>8} {'function':<28} {'us/call':>9}")
    for n in (1801, 3601):
        for label, func, number in cases(n):
            print(f"{n:>8} {label:<28} {per_call_us(func, number=number):>9.1f}")


if __name__ == "__main__":
    main()
