"""Brent's method for a root of a function of one variable in a bracket (the steady-state
search's root finder, :func:`assessment.loop.cosim.find_steady_state`).

It is here instead of scipy's so that the engine starts without importing scipy.optimize (a
third of a second per process); it takes the steps, and stops where, ``scipy.optimize.brentq``
does.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

EPS = float(np.finfo(float).eps)


def _check_tolerances(xtol: float, rtol: float) -> None:
    if not xtol > 0:
        raise ValueError(f"xtol must be positive, got {xtol}")
    if not rtol >= 4 * EPS:
        raise ValueError(f"rtol must be at least 4 * eps, got {rtol}")


def _interpolated(
    x_prev: float, f_prev: float, x_cur: float, f_cur: float, x_blk: float, f_blk: float
) -> float:
    """The secant step from the last two points, or the inverse quadratic one through all
    three when they differ."""
    if x_prev == x_blk:  # secant
        return -f_cur * (x_cur - x_prev) / (f_cur - f_prev)
    d_prev = (f_prev - f_cur) / (x_prev - x_cur)
    d_blk = (f_blk - f_cur) / (x_blk - x_cur)
    return -f_cur * (f_blk * d_blk - f_prev * d_prev) / (d_blk * d_prev * (f_blk - f_prev))


def _next_step(
    step_prev: float,
    step: float,
    half: float,
    delta: float,
    points: tuple[float, float, float, float, float, float],
) -> tuple[float, float]:
    """(the step before, the step) to take: the interpolated one when the last steps were
    long enough and it is short enough, else bisection (``half``, half the bracket)."""
    _, f_prev, _, f_cur, _, _ = points
    if abs(step_prev) > delta and abs(f_cur) < abs(f_prev):
        trial = _interpolated(*points)
        if 2 * abs(trial) < min(abs(step_prev), 3 * abs(half) - delta):
            return step, trial
    return half, half


def brentq(
    f: Callable[[float], float],
    a: float,
    b: float,
    *,
    xtol: float = 2e-12,
    rtol: float = 4 * EPS,
    maxiter: int = 100,
) -> float:
    """A root of ``f`` in [a, b], where f(a) and f(b) differ in sign, by Brent's method.

    Each step takes the inverse quadratic (or secant) step from the last three points when it
    is short enough, else bisects, so the bracket shrinks at least as surely as by bisection.
    Stops when the bracket is narrower than ``xtol + rtol * |x|`` (the semantics, and the
    iterates, of ``scipy.optimize.brentq``). Raises ValueError without a sign change and
    RuntimeError when ``maxiter`` steps do not converge.
    """
    _check_tolerances(xtol, rtol)
    x_prev, x_cur = float(a), float(b)
    f_prev, f_cur = float(f(x_prev)), float(f(x_cur))
    if f_prev * f_cur > 0:
        raise ValueError("f(a) and f(b) must have different signs")
    if f_prev == 0 or f_cur == 0:
        return x_prev if f_prev == 0 else x_cur
    # x_cur is the best estimate, x_blk the other end of the bracket, x_prev the last estimate.
    x_blk = f_blk = step_prev = step = 0.0
    for _ in range(maxiter):
        if f_prev * f_cur < 0:
            x_blk, f_blk = x_prev, f_prev
            step_prev = step = x_cur - x_prev
        if abs(f_blk) < abs(f_cur):  # keep the smaller residual as the estimate
            x_prev, x_cur, x_blk = x_cur, x_blk, x_cur
            f_prev, f_cur, f_blk = f_cur, f_blk, f_cur
        delta = (xtol + rtol * abs(x_cur)) / 2
        half = (x_blk - x_cur) / 2
        if f_cur == 0 or abs(half) < delta:
            return x_cur
        step_prev, step = _next_step(
            step_prev, step, half, delta, (x_prev, f_prev, x_cur, f_cur, x_blk, f_blk)
        )
        x_prev, f_prev = x_cur, f_cur
        x_cur += step if abs(step) > delta else (delta if half > 0 else -delta)
        f_cur = float(f(x_cur))
    raise RuntimeError(f"Brent's method did not converge in {maxiter} steps")
