"""The figure a criterion judges, from one run over its window: a simulated scenario's run or a
measured step.

A :class:`Run` is the window after the step: times tau from the step (s, tau[0] = 0), setpoint
r, process variable y (unit of y) and controller output u (%), with the setpoint and output
just before the step. The step S = r[-1] - r_before; a run whose setpoint does not step
(|S| <= 1e-9 max(1, |r[-1]|)) is a disturbance step.

The figures follow :mod:`assessment.advice.kpi` (rise time, overshoot, steady-state error,
time at a limit) and :mod:`assessment.advice.checks` (reversals with hysteresis, Hagglund's
oscillation detector), with the criterion's own settings:

- settling time: the first tau after the last sample with |y - r[-1]| >= w, where
  w = max(band |S|, band_abs); 0 if y never leaves the band, None (never settles) if the last
  sample is outside it;
- time in %: of the window tau[-1];
- overshoot in the unit of y: overshoot (%) |S| / 100; steady-state error in %: of |S|.

:func:`measure` gives (value, reason): a value in the criterion's unit, or None with the
reason: a :class:`NotApplicable` one where the criterion does not apply (a disturbance step
has no overshoot), else why the figure fails outright (never settles).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from assessment.acceptance.criteria import TIME_UNITS, Criterion
from assessment.advice import kpi, oscillation


@dataclass(frozen=True)
class Run:
    """One run's window (see the module docstring); ``eta`` where an optimal reference gives
    one, ``u_min``/``u_max`` the output limits (%)."""

    tau: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    r_before: float
    u_before: float | None
    u_min: float = 0.0
    u_max: float = 100.0
    eta: float | None = None

    @classmethod
    def of_trajectory(
        cls,
        trajectory: Mapping[str, Any],
        *,
        t_step: float,
        r_before: float,
        u_before: float | None,
        u_min: float = 0.0,
        u_max: float = 100.0,
        eta: float | None = None,
    ) -> Run:
        """A simulated run (``Trajectory.to_dict``: t, r, y, u over the window from t_step)."""
        t = np.asarray(trajectory["t"], dtype=float)
        return cls(
            tau=t - t_step,
            r=np.asarray(trajectory["r"], dtype=float),
            y=np.asarray(trajectory["y"], dtype=float),
            u=np.asarray(trajectory["u"], dtype=float),
            r_before=float(r_before),
            u_before=None if u_before is None else float(u_before),
            u_min=u_min,
            u_max=u_max,
            eta=eta,
        )

    @property
    def step(self) -> float:
        return float(self.r[-1]) - self.r_before

    @property
    def setpoint_step(self) -> bool:
        return abs(self.step) > 1e-9 * max(1.0, abs(float(self.r[-1])))

    @property
    def window(self) -> float:
        return float(self.tau[-1] - self.tau[0])

    def kpis(self) -> dict[str, float]:
        return kpi.compute_kpis(
            self.tau,
            self.r,
            self.y,
            self.u,
            t_step=0.0,
            u_min=self.u_min,
            u_max=self.u_max,
            r_before=self.r_before,
            u_before=self.u_before,
        )


class NotApplicable(str):
    """A reason why a figure does not exist for a run through no fault of the controller."""


def applies(criterion: Criterion, run: Run) -> str | None:
    """Why the criterion does not apply to the run (its scope), or None."""
    if criterion.scope == "setpoint_steps" and not run.setpoint_step:
        return "not a setpoint step"
    if criterion.scope == "disturbance_steps" and run.setpoint_step:
        return "not a disturbance step"
    return None


def measure(criterion: Criterion, run: Run) -> tuple[float | None, str | None]:
    """(value in the criterion's unit, None) or (None, why there is none)."""
    if run.tau.size < 2 or not (np.all(np.isfinite(run.y)) and np.all(np.isfinite(run.r))):
        return None, "the run has no finite window: it diverged"
    return _FIGURES[criterion.kpi](criterion, run)


def _time(criterion: Criterion, seconds: float, run: Run) -> float:
    if criterion.unit == "%":
        return 100.0 * seconds / max(run.window, 1e-12)
    return seconds / TIME_UNITS[criterion.unit]


def _settling(criterion: Criterion, run: Run):
    width = max(criterion.band * abs(run.step), criterion.band_abs)
    if width <= 0:
        return None, NotApplicable("no band: a disturbance step is judged in band_abs alone")
    outside = np.flatnonzero(np.abs(run.y - float(run.r[-1])) >= width)
    if outside.size == 0:
        return _time(criterion, float(run.tau[0]), run), None
    if outside[-1] + 1 >= run.tau.size:
        return None, f"y is not in the band of {width:.3g} at the end of the window"
    return _time(criterion, float(run.tau[outside[-1] + 1]), run), None


def _step_only(run: Run) -> str | None:
    return None if run.setpoint_step else NotApplicable("a disturbance step has no setpoint step")


def _rise(criterion: Criterion, run: Run):
    if (why := _step_only(run)) is not None:
        return None, why
    rise = run.kpis()["rise_time"]
    if math.isnan(rise):
        return None, "y does not reach 90 % of the step in the window"
    return _time(criterion, rise, run), None


def _overshoot(criterion: Criterion, run: Run):
    if (why := _step_only(run)) is not None:
        return None, why
    over = kpi.overshoot(run.y, run.r_before, float(run.r[-1]))
    return (over if criterion.unit == "%" else over * abs(run.step) / 100.0), None


def _steady(criterion: Criterion, run: Run):
    error = abs(run.kpis()["steady_state_error"])
    if criterion.unit == "y":
        return error, None
    if (why := _step_only(run)) is not None:
        return None, NotApplicable(f"{why} to take a share of")
    return 100.0 * error / abs(run.step), None


def _oscillation(criterion: Criterion, run: Run):
    found = oscillation.detect_oscillation(
        run.tau,
        run.r - run.y,
        amplitude=criterion.threshold,
        count=criterion.count,
        min_half_period=criterion.min_half_period,
    )
    return float(found.amplitude), None


def oscillates(criterion: Criterion, run: Run) -> bool:
    """Whether the run oscillates by the criterion's amplitude and count."""
    return oscillation.detect_oscillation(
        run.tau,
        run.r - run.y,
        amplitude=criterion.threshold,
        count=criterion.count,
        min_half_period=criterion.min_half_period,
    ).oscillating


def _reversals(criterion: Criterion, run: Run):
    if not np.all(np.isfinite(run.u)):
        return None, "the output is not finite"
    span = run.u_max - run.u_min
    u = run.u if run.u_before is None else np.concatenate([[run.u_before], run.u])
    turns = oscillation.count_reversals(u, deadband=criterion.deadband * span / 100.0)
    return turns / (max(run.window, 1e-9) / 3600.0), None


def _saturation(criterion: Criterion, run: Run):
    seconds = run.kpis()["saturation_time"]
    if math.isnan(seconds):
        return None, "the output is not finite"
    return _time(criterion, seconds, run), None


def _eta(criterion: Criterion, run: Run):
    if run.eta is None:
        return None, NotApplicable("no optimal reference to compare with")
    return float(run.eta), None


_FIGURES = {
    "settling_time": _settling,
    "rise_time": _rise,
    "overshoot": _overshoot,
    "steady_state_error": _steady,
    "oscillation": _oscillation,
    "reversals_per_hour": _reversals,
    "saturation_time": _saturation,
    "eta": _eta,
}
