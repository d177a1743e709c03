"""Loop health from normal operation: figures of a trend of y, r and u, with no step test.

The trend is on a uniform grid (``Series`` of ``assessment.measured.trends``: t in s, step h), with NaN
where the log had gaps; every figure uses the valid samples only, and the figures that follow
the signal in time (zero crossings, reversals, steps) run over each stretch without a gap on
its own. The control error is e = r - y (units of y).

    mean_abs_error       mean |e| over the valid samples (units of y)
    mean_error           mean e (the bias; > 0: y stays below the setpoint)
    outside_band         share of the valid samples with |e| > band (0..1)
    oscillation_index    share of the valid time inside Hägglund loads (0..1): half-cycles of e
                         between two zero crossings whose IAE exceeds that of a half sine of
                         amplitude ``amplitude`` (``assessment.advice.oscillation``) and that last
                         at most ``max_half_period`` (a longer one is an offset that a load or
                         a saturated output holds, not an oscillation); a sustained
                         oscillation larger than the amplitude gives ~1, a quiet loop 0
    loads_per_hour       those loads per valid hour
    oscillating          oscillation_index >= 0.5 (loads cover at least half the time)
    reversals_per_hour   actuator reversals by at least ``deadband`` (% of u) per valid hour
    travel_per_hour      sum |du| per valid hour (%/h); ``travel``, the total (%)
    saturated            share of the valid samples with u within ``saturation_tol`` of
                         u_min or u_max (0..1); ``saturated_low`` and ``saturated_high`` apart
    steps                setpoint steps of at least ``step_min`` (units of y) that hold for at
                         least ``step_hold`` s: their number and, per step, the 10-90 % rise
                         time, settling time and overshoot of ``assessment.advice.kpi.compute_kpis``
                         over the hold; ``rise_time`` the median rise time (s) of those that
                         reached 90 %, ``unreached`` how many did not (sluggish)

A sample counts for its interval up to the next one, so shares are of samples.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from assessment.advice import kpi
from assessment.advice.oscillation import count_reversals, half_cycles
from assessment.measured.trends import runs

#: The figures of :class:`Health`, in the order of the tables (CSV columns, the league).
FIGURES = (
    "mean_abs_error",
    "outside_band",
    "oscillation_index",
    "loads_per_hour",
    "reversals_per_hour",
    "travel_per_hour",
    "saturated",
    "n_steps",
    "rise_time",
)


@dataclass(frozen=True)
class HealthOptions:
    """How the figures are taken (units of y unless said otherwise).

    band: the error band (> 0); amplitude: the smallest oscillation amplitude that makes a
    load (None: the band); max_half_period: the longest half-cycle that counts as one (s);
    deadband: the actuator reversal hysteresis (% of u); u_min, u_max:
    the output limits (%); saturation_tol: how near a limit counts as at it (% of u);
    step_min: the smallest setpoint step (None: twice the band); step_hold: how long a new
    setpoint must hold to count as a step (s); settling_band: fraction of the step.
    """

    band: float = 0.5
    amplitude: float | None = None
    deadband: float = 2.0
    u_min: float = 0.0
    u_max: float = 100.0
    saturation_tol: float = 0.5
    max_half_period: float = 3600.0
    step_min: float | None = None
    step_hold: float = 1800.0
    settling_band: float = 0.05

    def __post_init__(self) -> None:
        for name in ("band", "deadband", "step_hold", "settling_band", "max_half_period"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0, got {value!r}")
        for name in ("amplitude", "step_min"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0 or None, got {value!r}")
        if not self.u_max > self.u_min:
            raise ValueError(f"u_max must be > u_min, got {self.u_min}, {self.u_max}")


@dataclass(frozen=True)
class Health:
    """The figures of one trend (see the module docstring); None where not defined (no valid
    samples, no u, no steps)."""

    hours: float
    coverage: float
    mean_abs_error: float | None
    mean_error: float | None
    outside_band: float | None
    oscillation_index: float | None
    loads_per_hour: float | None
    oscillating: bool
    reversals_per_hour: float | None
    travel: float | None
    travel_per_hour: float | None
    saturated: float | None
    saturated_low: float | None
    saturated_high: float | None
    n_steps: int
    rise_time: float | None
    unreached: int
    steps: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def loop_health(
    t: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    u: np.ndarray | None = None,
    *,
    options: HealthOptions | None = None,
) -> Health:
    """The health figures of a trend: t (s, uniform grid, shape (n,)), y and r (units of y),
    u (%, or None when the trend has no output); NaN marks a gap in any of them."""
    o = options or HealthOptions()
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    r = np.asarray(r, dtype=float)
    if not (t.ndim == 1 and t.shape == y.shape == r.shape):
        raise ValueError(f"t, y, r must be 1-D of one length, got {t.shape}, {y.shape}, {r.shape}")
    if t.size < 2:
        raise ValueError("a trend needs at least two samples")
    h = float(np.median(np.diff(t)))
    valid = np.isfinite(y) & np.isfinite(r)
    if u is not None:
        u = np.asarray(u, dtype=float)
        if u.shape != t.shape:
            raise ValueError(f"u must have the shape of t, got {u.shape}, {t.shape}")
        valid &= np.isfinite(u)
    segments = [(a, b) for a, b in runs(valid) if b - a >= 2]
    n_valid = int(np.count_nonzero(valid))
    hours = n_valid * h / 3600.0
    if n_valid == 0:
        return _empty(t.size)
    e = r - y
    ev = e[valid]
    error = _error_figures(t, e, segments, hours, n_valid, o)
    actuator = _actuator_figures(u, valid, segments, hours, o)
    steps = _steps(t, y, r, u, segments, o)
    reached = [s["rise_time"] for s in steps if s["rise_time"] is not None]
    return Health(
        hours=hours,
        coverage=n_valid / t.size,
        mean_abs_error=float(np.mean(np.abs(ev))),
        mean_error=float(np.mean(ev)),
        outside_band=float(np.mean(np.abs(ev) > o.band)),
        **error,
        **actuator,
        n_steps=len(steps),
        rise_time=float(np.median(reached)) if reached else None,
        unreached=len(steps) - len(reached),
        steps=steps,
    )


def _empty(n: int) -> Health:
    return Health(0.0, 0.0, *([None] * 5), False, *([None] * 5), 0, None, 0, [])


def _error_figures(t, e, segments, hours, n_valid, o: HealthOptions) -> dict:
    """oscillation_index, loads_per_hour and oscillating over the gap-free stretches."""
    amplitude = o.band if o.amplitude is None else o.amplitude
    loaded, loads = 0.0, 0
    for a, b in segments:
        _, durations, iae = half_cycles(t[a:b], e[a:b])
        equivalent = np.pi * iae / (2.0 * np.maximum(durations, 1e-300))
        load = (equivalent > amplitude) & (durations <= o.max_half_period)
        loads += int(np.count_nonzero(load))
        loaded += float(np.sum(durations[load]))
    h = (hours * 3600.0) / n_valid
    index = min(1.0, loaded / (n_valid * h))
    return {
        "oscillation_index": index,
        "loads_per_hour": loads / hours if hours > 0 else None,
        "oscillating": index >= 0.5,
    }


def _actuator_figures(u, valid, segments, hours, o: HealthOptions) -> dict:
    """reversals_per_hour, travel, travel_per_hour and the saturated shares."""
    if u is None:
        return dict.fromkeys(
            (
                "reversals_per_hour",
                "travel",
                "travel_per_hour",
                "saturated",
                "saturated_low",
                "saturated_high",
            )
        )
    reversals = sum(count_reversals(u[a:b], deadband=o.deadband) for a, b in segments)
    travel = sum(float(np.sum(np.abs(np.diff(u[a:b])))) for a, b in segments)
    uv = u[valid]
    low = float(np.mean(uv <= o.u_min + o.saturation_tol))
    high = float(np.mean(uv >= o.u_max - o.saturation_tol))
    per_hour = hours > 0
    return {
        "reversals_per_hour": reversals / hours if per_hour else None,
        "travel": travel,
        "travel_per_hour": travel / hours if per_hour else None,
        "saturated": low + high,
        "saturated_low": low,
        "saturated_high": high,
    }


def setpoint_steps(r: np.ndarray, *, step_min: float) -> np.ndarray:
    """Indices k where r[k] - r[k-1] is at least ``step_min`` in size (shape (m,))."""
    jumps = np.abs(np.diff(np.asarray(r, dtype=float)))
    return np.flatnonzero(jumps >= step_min) + 1


def _steps(t, y, r, u, segments, o: HealthOptions) -> list[dict]:
    """Each setpoint step that holds for ``step_hold`` inside a gap-free stretch, with the
    step metrics of ``kpi.compute_kpis`` over the hold."""
    step_min = 2.0 * o.band if o.step_min is None else o.step_min
    out = []
    for a, b in segments:
        ks = setpoint_steps(r[a:b], step_min=step_min) + a
        ends = [*ks[1:], b]
        for k, end in zip(ks, ends[: len(ks)], strict=True):
            if t[end - 1] - t[k] < o.step_hold:
                continue
            stop = int(np.searchsorted(t, t[k] + o.step_hold, side="right"))
            window = slice(k - 1, min(stop, end))
            uu = np.zeros(window.stop - window.start) if u is None else u[window]
            m = kpi.compute_kpis(
                t[window],
                r[window],
                y[window],
                uu,
                t_step=float(t[k]),
                u_min=o.u_min,
                u_max=o.u_max,
                settling_band=o.settling_band,
                r_before=float(r[k - 1]),
            )
            out.append(
                {
                    "t": float(t[k]),
                    "size": float(r[k] - r[k - 1]),
                    "rise_time": _finite(m["rise_time"]),
                    "settling_time": _finite(m["settling_time"]),
                    "overshoot": _finite(m["overshoot"]),
                }
            )
    return out


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
