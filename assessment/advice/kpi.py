"""KPIs of one closed-loop trajectory over the assessment window.

The window is every sample with t >= t_step (the setpoint step at the end of the initialization
time); time inside it is measured from the step, tau = t - t_step (s). The control error is
e = r - y (K for a temperature loop). Integrals use the trapezoidal rule on the sample grid:

    IAE = int |e| dtau (K s)        ITAE = int tau |e| dtau (K s^2)
    ISE = int e^2 dtau (K^2 s)      ITSE = int tau e^2 dtau (K^2 s^2)

Step metrics refer to the setpoint step of size S = r_final - r_before, where r_final is the
last setpoint of the window and r_before the setpoint just before the step. With the progress
d = y - r_before and s = sign(S), on the sample grid (no interpolation between samples, as
python-control's ``step_info``, so the resolution is the communication step):

    rise_time      tau of the first sample with s*(d - 0.9 S) >= 0 minus tau of the first
                   sample with s*(d - 0.1 S) >= 0 (10 % -> 90 % of the step); NaN if the 90 %
                   mark is never reached.
    settling_time  tau of the first sample after the last sample outside the band,
                   |d/S - 1| >= settling_band (i.e. |y - r_final| >= band * |S|): the time from
                   which y stays inside the band to the end of the window; 0 if y never leaves
                   it; NaN if the last sample is outside (never settles).
    overshoot      100 * (max(s*d) - |S|) / |S| (% of the step beyond the final setpoint, in
                   the step's direction), 0 if y never passes the final setpoint.

These equal ``control.step_info(y - r_before, tau, final_output=S, SettlingTimeThreshold=band)``
except: step_info indexes an empty array when the 10 % or 90 % mark is never reached (here NaN),
and it counts a response that runs the wrong way further than |S| as overshoot (here 0).
A step smaller than 1e-9 * max(1, |r_final|) makes all three NaN.

Other metrics: ``steady_state_error`` = mean of r - y over the last 5 % of the window (at least
the last sample); actuator metrics use u (percent), which the loop holds over [t_k, t_k+1):
``actuator_travel`` = sum |du| (%), ``reversals`` = sign changes of du after dropping moves with
|du| < 1e-6 * (u_max - u_min), ``saturation_time`` = time (s) with u within 1e-9 * (u_max - u_min)
of u_min or u_max, each sample counted for its interval up to the next sample. The move at the
step (from the last sample before the window, or ``u_before``) counts towards travel and
reversals.

Non-finite r or y in the window make the error-based KPIs NaN; non-finite u, the actuator
metrics. Fewer than two samples in the window: everything NaN. The values are floats (reversals
too); JSON cannot hold NaN, the caller turns it into null.
"""

from __future__ import annotations

import math

import numpy as np

KPI_NAMES = ("iae", "itae", "ise", "itse")

STEP_NAMES = ("rise_time", "settling_time", "overshoot", "steady_state_error")
ACTUATOR_NAMES = ("actuator_travel", "reversals", "saturation_time")
#: Every key of :func:`compute_kpis`, in a stable order (e.g. for CSV columns).
ALL_NAMES = KPI_NAMES + STEP_NAMES + ACTUATOR_NAMES

_NAN = float("nan")


class Partial(float):
    """An integral KPI known from below: a run stopped early, at ``fraction`` of its window
    (0..1), once its running value (this float) exceeded the limit it was given; the KPI of
    the whole window is at least this."""

    fraction: float

    def __new__(cls, value: float, fraction: float) -> Partial:
        obj = super().__new__(cls, value)
        obj.fraction = float(fraction)
        return obj

    def __reduce__(self):  # (it crosses process pipes)
        return (Partial, (float(self), self.fraction))


def integral_kpi(name: str, tau: np.ndarray, e: np.ndarray) -> float:
    """One integral KPI ("iae", "itae", "ise" or "itse") of the error e over times tau.

    tau: times since the step (s, shape (n,), increasing); e: control error at those times
    (shape (n,)). Trapezoidal rule on the given samples. This sits on the optimiser's hot path
    (hundreds of calls per scenario), so it allocates two arrays of n and no more.
    """
    tau = np.asarray(tau, dtype=float)
    e = np.asarray(e, dtype=float)
    if name == "iae":
        f = np.abs(e)
    elif name == "itae":
        f = np.abs(e)
        f *= tau
    elif name == "ise":
        f = e * e
    elif name == "itse":
        f = e * e
        f *= tau
    else:
        raise ValueError(f"unknown integral KPI {name!r}; expected one of {KPI_NAMES}")
    if f.size < 2:
        return 0.0
    dt = np.subtract(tau[1:], tau[:-1])  # np.diff costs 4x more in call overhead at this size
    # sum dt_k (f_k + f_k+1) / 2 as two dot products: no temporary for f_k + f_k+1.
    return 0.5 * float(np.dot(dt, f[1:]) + np.dot(dt, f[:-1]))


def compute_kpis(
    t: np.ndarray,
    r: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    *,
    t_step: float,
    u_min: float = 0.0,
    u_max: float = 100.0,
    settling_band: float = 0.05,
    r_before: float | None = None,
    u_before: float | None = None,
) -> dict[str, float]:
    """All KPIs of one trajectory over the window t >= t_step (see the module docstring).

    t: sample times (s, shape (N,), increasing); r, y: setpoint and process variable at t
    (shape (N,)); u: controller output (%, shape (N,)), applied over [t_k, t_k+1).
    t_step: start of the window (s). u_min, u_max: output limits (%). settling_band: fraction
    of the step size. r_before, u_before: setpoint and output before the step; None takes the
    last sample before the window, and, if the trajectory starts at the step, y at the step
    for r_before (the quasi-steady state the system was brought to) and no move for u_before.
    Returns a dict with the keys of ``ALL_NAMES``.
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    y = np.asarray(y, dtype=float)
    u = np.asarray(u, dtype=float)
    if not (t.ndim == 1 and t.shape == r.shape == y.shape == u.shape):
        raise ValueError(
            f"t, r, y, u must be 1-D of one length, got {t.shape}, {r.shape}, {y.shape}, {u.shape}"
        )
    # t comes from an integer step counter times h; the tolerance keeps the sample at the step
    # when k * h rounds just below t_step.
    first = int(np.searchsorted(t, t_step - 1e-9 * max(1.0, abs(t_step)), side="left"))
    result = dict.fromkeys(ALL_NAMES, _NAN)
    if t.size - first < 2:
        return result
    tau = t[first:] - t_step
    tau[0] = max(tau[0], 0.0)
    r_w, y_w, u_w = r[first:], y[first:], u[first:]
    if r_before is None:
        r_before = float(r[first - 1]) if first > 0 else float(y_w[0])
    if u_before is None and first > 0:
        u_before = float(u[first - 1])

    e = r_w - y_w
    if np.all(np.isfinite(e)) and math.isfinite(r_before):
        for name in KPI_NAMES:
            result[name] = integral_kpi(name, tau, e)
        result.update(_step_metrics(tau, y_w, r_before, float(r_w[-1]), settling_band))
        tail = tau >= 0.95 * tau[-1]
        result["steady_state_error"] = float(np.mean(e[tail]))
    if np.all(np.isfinite(u_w)) and (u_before is None or math.isfinite(u_before)):
        result.update(_actuator_metrics(tau, u_w, u_before, u_min, u_max))
    return result


def _step_metrics(
    tau: np.ndarray, y: np.ndarray, r_before: float, r_final: float, band: float
) -> dict[str, float]:
    """rise_time, settling_time (s) and overshoot (%) of y for the step r_before -> r_final."""
    step = r_final - r_before
    if abs(step) <= 1e-9 * max(1.0, abs(r_final)):
        return {"rise_time": _NAN, "settling_time": _NAN, "overshoot": _NAN}
    sign = 1.0 if step > 0 else -1.0
    d = y - r_before
    # The forms below are step_info's own, so that ties at a threshold fall the same way.
    reached_10 = np.flatnonzero(sign * (d - 0.1 * step) >= 0)
    reached_90 = np.flatnonzero(sign * (d - 0.9 * step) >= 0)
    rise = float(tau[reached_90[0]] - tau[reached_10[0]]) if reached_90.size else _NAN

    outside = np.flatnonzero(np.abs(d / step - 1.0) >= band)
    if outside.size == 0:
        settling = float(tau[0])
    elif outside[-1] + 1 < tau.size:
        settling = float(tau[outside[-1] + 1])
    else:
        settling = _NAN

    return {
        "rise_time": rise,
        "settling_time": settling,
        "overshoot": overshoot(y, r_before, r_final),
    }


def overshoot(y: np.ndarray, r_before: float, r_final: float) -> float:
    """Overshoot (%) of y (shape (n,)) for the step r_before -> r_final (module docstring);
    NaN for a step smaller than 1e-9 * max(1, |r_final|)."""
    step = r_final - r_before
    if abs(step) <= 1e-9 * max(1.0, abs(r_final)):
        return _NAN
    sign = 1.0 if step > 0 else -1.0
    beyond = float(np.max(sign * (np.asarray(y, dtype=float) - r_before))) - abs(step)
    return 100.0 * beyond / abs(step) if beyond > 0 else 0.0


def _actuator_metrics(
    tau: np.ndarray, u: np.ndarray, u_before: float | None, u_min: float, u_max: float
) -> dict[str, float]:
    """actuator_travel (%), reversals (count) and saturation_time (s) of u over the window."""
    span = u_max - u_min
    moves = np.diff(u) if u_before is None else np.diff(u, prepend=u_before)
    significant = moves[np.abs(moves) >= 1e-6 * span]
    signs = np.sign(significant)
    reversals = int(np.count_nonzero(signs[1:] != signs[:-1]))
    tol = 1e-9 * span
    saturated = (u[:-1] <= u_min + tol) | (u[:-1] >= u_max - tol)
    return {
        "actuator_travel": float(np.sum(np.abs(moves))),
        "reversals": float(reversals),
        "saturation_time": float(np.sum(np.diff(tau)[saturated])),
    }
