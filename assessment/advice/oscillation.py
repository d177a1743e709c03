"""Sustained oscillation of a control loop, and actuator reversals worth counting.

The oscillation detector follows Hägglund's idea: a loop that oscillates keeps producing large
areas of the control error between its zero crossings. Between two successive zero crossings
of e = r - y (a half-cycle of duration d_k, s) the detector integrates IAE_k = int |e| dt
(units of e times s). A half-cycle is a *load* when

    IAE_k > 2 a d_k / pi,

which is the IAE of a half period of a sine of amplitude ``a`` lasting d_k (int_0^pi a sin =
2a, scaled by d_k / pi): a sine of amplitude A gives loads exactly when A > a. Hägglund takes
the limit 2a / omega_u at the ultimate frequency; here each half-cycle's own duration stands
for pi / omega, so no frequency has to be known. Half-cycles shorter than ``min_half_period``
(noise chattering across the setpoint) are no loads, and the stretch after the last crossing
is not a half-cycle (it has not ended).

The loop oscillates when at least ``count`` loads end inside the supervision window, the last
``window`` seconds of the signal (default: its second half). A decaying oscillation stops
producing loads once its amplitude falls below ``a``; a step response with one overshoot
produces one or two loads; both fall short of ``count`` in the window's end.

Reversals: the actuator output u reverses when it turns back by at least ``deadband`` (units
of u, e.g. %) from its last extreme (hysteresis counting). Small moves that a converging loop
makes forever around its steady state are not counted; a valve or pump that wears does so on
the large ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OscillationResult:
    """The detector's verdict: ``oscillating``, the loads in the supervision window and in the
    whole signal, and the largest half-cycle amplitude equivalent (pi IAE / 2 d, units of e)
    among the window's half-cycles (0 if none)."""

    oscillating: bool
    loads_in_window: int
    loads_total: int
    amplitude: float

    def to_dict(self) -> dict:
        return {
            "oscillating": self.oscillating,
            "loads_in_window": self.loads_in_window,
            "loads_total": self.loads_total,
            "amplitude": self.amplitude,
        }


def half_cycles(t: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The completed half-cycles of ``e`` (shape (n,)) over times ``t`` (s, increasing): their
    end times (s), durations (s) and IAEs (trapezoidal, units of e times s), shapes (m,).

    A zero crossing lies between samples of opposite sign, at the linear interpolation; a
    sample exactly 0 belongs to the half-cycle that follows.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    sign = np.sign(e)
    nonzero = np.flatnonzero(sign != 0)
    if nonzero.size < 2:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    s = sign[nonzero]
    flips = nonzero[1:][s[1:] != s[:-1]]  # first sample of each new sign
    crossings, before = [], []
    for k in flips:
        j = k - 1
        while sign[j] == 0:  # the last nonzero sample before k
            j -= 1
        t0, t1, e0, e1 = t[j], t[k], e[j], e[k]
        crossings.append(t0 + (t1 - t0) * e0 / (e0 - e1))
        before.append(j)
    if len(crossings) < 2:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    at = np.asarray(crossings)
    j = np.asarray(before)
    # IAE from the start to each crossing: the trapezoids up to sample j, then the triangle
    # of |e| from sample j to the crossing (e is linear between samples).
    cumulative = _cumulative_abs(t, e)
    upto = cumulative[j] + 0.5 * np.abs(e[j]) * (at - t[j])
    return at[1:], np.diff(at), np.diff(upto)


def _cumulative_abs(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """int_t0^t_k |e| dt at every sample (trapezoids; a segment that changes sign integrates
    as two triangles)."""
    a, b = np.abs(e[:-1]), np.abs(e[1:])
    same = np.sign(e[:-1]) * np.sign(e[1:]) >= 0
    total = np.maximum(a + b, 1e-300)
    area = np.where(same, 0.5 * (a + b), 0.5 * (a * a + b * b) / total)
    return np.concatenate([[0.0], np.cumsum(area * np.diff(t))])


def detect_oscillation(
    t: np.ndarray,
    e: np.ndarray,
    *,
    amplitude: float,
    count: int = 4,
    window: float | None = None,
    min_half_period: float = 0.0,
) -> OscillationResult:
    """Whether the control error ``e`` (shape (n,)) over times ``t`` (s) oscillates at the end.

    amplitude: the largest acceptable oscillation amplitude ``a`` (units of e, > 0); count: the
    loads in the supervision window that make it an oscillation; window: the supervision
    window's length (s), the last part of the signal; None = the second half of the signal;
    min_half_period: half-cycles shorter than this (s) are no loads. See the module docstring.
    """
    if not amplitude > 0:
        raise ValueError(f"amplitude must be > 0, got {amplitude}")
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.size < 2 or not np.all(np.isfinite(e)):
        return OscillationResult(False, 0, 0, 0.0)
    ends, durations, iae = half_cycles(t, e)
    equivalent = np.pi * iae / (2.0 * np.maximum(durations, 1e-300))
    load = (equivalent > amplitude) & (durations >= min_half_period)
    span = float(t[-1] - t[0])
    start = float(t[-1]) - (0.5 * span if window is None else min(window, span))
    inside = ends >= start
    n_window = int(np.count_nonzero(load & inside))
    largest = float(equivalent[inside].max()) if np.any(inside) else 0.0
    return OscillationResult(n_window >= count, n_window, int(np.count_nonzero(load)), largest)


def count_reversals(u: np.ndarray, *, deadband: float) -> int:
    """Reversals of the output ``u`` (shape (n,)): turns back by at least ``deadband`` (units
    of u, > 0) from the last extreme, after a first move of at least ``deadband``."""
    if not deadband > 0:
        raise ValueError(f"deadband must be > 0, got {deadband}")
    u = np.asarray(u, dtype=float)
    if u.size < 2 or not np.all(np.isfinite(u)):
        return 0
    moved = np.flatnonzero(np.abs(u - u[0]) >= deadband)
    if moved.size == 0:
        return 0
    first = int(moved[0])
    direction = 1.0 if u[first] > u[0] else -1.0  # +1 rising, -1 falling
    extreme = float(u[first])
    reversals = 0
    for value in u[first + 1 :]:
        ahead = direction * (float(value) - extreme)  # > 0: further the same way
        if ahead > 0:
            extreme = float(value)
        elif -ahead >= deadband:
            direction, extreme, reversals = -direction, float(value), reversals + 1
    return reversals
