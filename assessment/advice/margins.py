"""Robustness margins of a PID on a first-order-plus-dead-time plant, from the exact loop.

The plant is G(s) = K exp(-L s) / (T s + 1) (``tuning.FopdtModel``: K in units of y per %, T
and L in s); the controller the built-in PID with its derivative filter (N = derivative_filter)

    C(s) = Kp (1 + 1 / (Ti s) + Td s / (1 + Td s / N)),

Kp in % per unit of y, Ti = None for no integral action. The action makes the loop's feedback
negative, so the loop transfer function is L(s) = |K| C(s) exp(-L s) / (T s + 1). On the
imaginary axis everything is closed form:

    |L(jw)|   = |K| |C(jw)| / sqrt(1 + (w T)^2)
    arg L(jw) = arg C(jw) - atan(w T) - w L        (continuous in w; arg C in (-90, 90) deg)

The gain crossovers (|L| = 1) and the phase crossovers (arg L = -180 deg) are the roots of
these expressions, bracketed on a logarithmic frequency grid and refined by Brent's method.
Phase margin = 180 deg + arg L at the gain crossover (the smallest over all crossovers); gain
margin = 1 / |L| at the first phase crossover (the one that limits a rise of the gain); the
maximum sensitivity Ms = max_w 1 / |1 + L(jw)|, refined around the grid's peak. The
sampled loop adds the hold's h/2 of delay, which the caller passes as ``extra_delay``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Grid points per decade of frequency for bracketing the crossovers.
POINTS_PER_DECADE = 400


@dataclass(frozen=True)
class Margins:
    """gain_margin (1, inf without phase crossover), phase_margin (deg, inf without gain
    crossover), ms (1), and the crossover frequencies (rad/s, None when absent)."""

    gain_margin: float
    phase_margin: float
    ms: float
    w_gain: float | None
    w_phase: float | None

    def to_dict(self) -> dict:
        return {
            "gain_margin": self.gain_margin,
            "phase_margin": self.phase_margin,
            "ms": self.ms,
            "w_gain": self.w_gain,
            "w_phase": self.w_phase,
        }


def loop_response(
    w: np.ndarray,
    *,
    kp: float,
    ti: float | None,
    td: float,
    gain: float,
    time_constant: float,
    dead_time: float,
    derivative_filter: float = 10.0,
) -> tuple[np.ndarray, np.ndarray]:
    """|L(jw)| (1) and arg L(jw) (rad, continuous) at frequencies ``w`` (rad/s, shape (n,))."""
    w = np.asarray(w, dtype=float)
    jw = 1j * w
    c = np.ones_like(jw)
    if ti is not None:
        c = c + 1.0 / (ti * jw)
    if td > 0:
        c = c + td * jw / (1.0 + td * jw / derivative_filter)
    c = kp * c
    magnitude = abs(gain) * np.abs(c) / np.sqrt(1.0 + (w * time_constant) ** 2)
    phase = np.angle(c) - np.arctan(w * time_constant) - w * dead_time
    return magnitude, phase


def pid_fopdt_margins(
    *,
    kp: float,
    ti: float | None,
    td: float,
    gain: float,
    time_constant: float,
    dead_time: float,
    derivative_filter: float = 10.0,
    extra_delay: float = 0.0,
) -> Margins:
    """The gain margin, phase margin and Ms of the PID on the FOPDT plant (module docstring).

    kp (%/unit of y, > 0), ti (s or None), td (s, >= 0); gain (unit of y per %, nonzero),
    time_constant and dead_time (s, >= 0); extra_delay (s) adds to the dead time.
    """
    if not (kp > 0 and gain != 0):
        raise ValueError("kp must be > 0 and the plant gain nonzero")
    delay = dead_time + extra_delay
    args = dict(
        kp=kp,
        ti=ti,
        td=td,
        gain=gain,
        time_constant=time_constant,
        dead_time=delay,
        derivative_filter=derivative_filter,
    )
    w = _grid(time_constant, delay, ti, td, derivative_filter)
    mag, phase = loop_response(w, **args)

    def log_mag(x: float) -> float:
        return math.log(loop_response(np.array([x]), **args)[0][0])

    def phase_plus_pi(x: float) -> float:
        return float(loop_response(np.array([x]), **args)[1][0]) + math.pi

    gain_crossings = _roots(w, np.log(mag), log_mag)
    phase_crossings = _roots(w, phase + math.pi, phase_plus_pi)
    if gain_crossings:
        pms = [
            math.degrees(math.pi + loop_response(np.array([x]), **args)[1][0])
            for x in gain_crossings
        ]
        k = int(np.argmin(pms))
        phase_margin, w_gain = float(pms[k]), gain_crossings[k]
    else:
        phase_margin, w_gain = math.inf, None
    if phase_crossings:
        w_phase = phase_crossings[0]
        gain_margin = 1.0 / float(loop_response(np.array([w_phase]), **args)[0][0])
    else:
        gain_margin, w_phase = math.inf, None
    return Margins(gain_margin, phase_margin, _ms(w, mag, phase, args), w_gain, w_phase)


def _grid(time_constant: float, delay: float, ti: float | None, td: float, n: float) -> np.ndarray:
    """Frequencies (rad/s) from four decades below the slowest time of the loop to three above
    the fastest, ``POINTS_PER_DECADE`` per decade."""
    times = [x for x in (time_constant, delay, ti or 0.0, td, td / n if td > 0 else 0.0) if x > 0]
    slow, fast = (max(times), min(times)) if times else (1.0, 1.0)
    lo, hi = math.log10(1e-4 / slow), math.log10(1e3 / fast)
    return np.logspace(lo, hi, max(int((hi - lo) * POINTS_PER_DECADE), 100))


def _roots(w: np.ndarray, values: np.ndarray, f) -> list[float]:
    """Every root of ``f`` bracketed by a sign change of ``values`` on the grid ``w``, refined
    by Brent's method, ascending."""
    # Imported when margins are computed: scipy.optimize adds 0.45-0.56 s to the 0.54-0.60 s
    # that importing assessment.pipeline takes (measured twice with time.perf_counter).
    from scipy.optimize import brentq

    change = np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)
    return [float(brentq(f, w[i], w[i + 1], xtol=1e-12, rtol=1e-12)) for i in change]


def _ms(w: np.ndarray, mag: np.ndarray, phase: np.ndarray, args: dict) -> float:
    """max_w 1/|1 + L(jw)|: the grid's peak, refined by a bounded search between its
    neighbours."""
    from scipy.optimize import minimize_scalar  # when needed, as in _roots

    def distance(x: float) -> float:
        m, p = loop_response(np.array([x]), **args)
        return float(abs(1.0 + m[0] * np.exp(1j * p[0])))

    d = np.abs(1.0 + mag * np.exp(1j * phase))
    k = int(np.argmin(d))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
    best = minimize_scalar(distance, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
    return 1.0 / min(float(best.fun), float(d[k]))


def margins_of(
    plant_model: dict | None,
    *,
    kp: float,
    ti: float | None,
    td: float,
    derivative_filter: float = 10.0,
    extra_delay: float = 0.0,
) -> Margins | None:
    """The margins for a scenario's identified model (``reference.plant_model``: gain,
    time_constant, dead_time), or None without a usable model."""
    if not plant_model or not plant_model.get("gain"):
        return None
    return pid_fopdt_margins(
        kp=kp,
        ti=ti,
        td=td,
        gain=float(plant_model["gain"]),
        time_constant=float(plant_model["time_constant"]),
        dead_time=float(plant_model["dead_time"]),
        derivative_filter=derivative_filter,
        extra_delay=extra_delay,
    )
