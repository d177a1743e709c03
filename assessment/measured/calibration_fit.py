"""The fits of a calibration's objective (:class:`assessment.measured.calibration.Objective`) over the
tuners normalised to [0, 1]: bounded least squares with the Jacobian kept, or differential
evolution, each counted against a budget of simulations.

Least squares takes its forward-difference Jacobians from :func:`jacobian` (steps of 1e-3 of
a tuner's range, inwards at the upper bound) and keeps them: the first one, at the start, is
the screening's local effects when the caller computed it before the fit, and the last one, at
the optimum, gives the uncertainty. So the default calibration spends no simulation on either
beyond those of the fit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

Progress = Callable[[dict], None]

STEP = 1e-3  # forward-difference step, as a share of a tuner's range


class Budget(Exception):
    """The fit spent its simulations."""


class Tracker:
    """Counts evaluations against ``budget`` (the objective's count), keeps the best point
    and the trace (evaluations, seconds, best); reports every evaluation to ``progress``
    ({"phase": "fit", "stage", "evaluations" (of this fit), "budget", "objective" (best)})."""

    def __init__(self, obj: Any, budget: int, progress: Progress | None, stage: str):
        self.obj, self.budget, self.progress, self.stage = obj, budget, progress, stage
        self.start = obj.evaluations
        self.best_x: np.ndarray | None = None
        self.best = math.inf
        self.trace: list[tuple[int, float, float]] = []
        self.t0 = time.perf_counter()

    def evaluate(self, x: np.ndarray, *, probe: bool = False) -> tuple[np.ndarray, float]:
        """Residuals and objective at x; a probe (a Jacobian's step) is not a candidate for
        the best point."""
        if self.obj.evaluations >= self.budget:
            raise Budget
        simulated = self.obj.simulate(self.obj.values(x))
        value = self.obj.objective(self.obj.nrmse(simulated))
        if value < self.best and not probe:
            self.best, self.best_x = value, np.array(x, dtype=float)
        self.trace.append((self.obj.evaluations, time.perf_counter() - self.t0, self.best))
        if self.progress:
            self.progress(
                {
                    "phase": "fit",
                    "stage": self.stage,
                    "evaluations": self.obj.evaluations - self.start,
                    "budget": self.budget - self.start,
                    "objective": self.best if math.isfinite(self.best) else None,
                }
            )
        return self.obj.residuals_of(simulated), value


def jacobian(
    f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, r0: np.ndarray, *, step: float = STEP
) -> np.ndarray:
    """Forward-difference Jacobian of f (normalised tuners -> residuals) at x, where
    f(x) = r0: shape (m, p), per whole range of each tuner; steps inwards at an upper bound."""
    cols = []
    for i in range(x.size):
        xi = np.array(x, dtype=float)
        h = step if xi[i] + step <= 1.0 else -step
        xi[i] += h
        cols.append((f(xi) - r0) / h)
    return np.column_stack(cols) if cols else np.zeros((r0.size, 0))


def fit_least_squares(
    x0: np.ndarray, tracker: Tracker, jac0: np.ndarray | None = None
) -> dict[str, Any]:
    """Bounded trust-region reflective least squares from x0 (normalised). jac0: the
    Jacobian at x0 if known. Returns {"success", "message", "x" (the optimum, normalised),
    "jacobian" (at x, or None if the budget ran out first)}."""
    # scipy.optimize is imported when a fit runs: the command line and the assessment start
    # without scipy (tests/assessment/test_boundary.py), and only calibrations need it here.
    from scipy.optimize import least_squares

    x0 = np.clip(np.asarray(x0, dtype=float), 0.0, 1.0)
    latest: list[tuple[np.ndarray, np.ndarray]] = [] if jac0 is None else [(x0, jac0)]

    def known(x: np.ndarray) -> np.ndarray | None:
        """The Jacobian kept at x (scipy moves a start on a bound inwards by 1e-10)."""
        return next((j for at, j in latest if np.allclose(at, x, rtol=0.0, atol=1e-9)), None)

    def fun(x: np.ndarray) -> np.ndarray:
        return tracker.evaluate(x)[0]

    def jac(x: np.ndarray) -> np.ndarray:
        j = known(x)
        if j is None:
            x = np.array(x, dtype=float)
            r0 = fun(x)  # just simulated by the fit: answered from memory
            j = jacobian(lambda xi: tracker.evaluate(xi, probe=True)[0], x, r0)
            latest[:] = [(x, j)]
        return j

    try:
        res = least_squares(
            fun,
            x0,
            jac=jac,
            bounds=(0.0, 1.0),
            method="trf",
            x_scale=1.0,
            ftol=1e-8,
            xtol=1e-6,
            gtol=1e-8,
            max_nfev=10 * tracker.budget,
        )
    except Budget:
        return {
            "success": False,
            "message": "the simulation budget (max_evaluations) is spent",
            "x": tracker.best_x,
            "jacobian": None,
        }
    return {
        "success": bool(res.success),
        "message": str(res.message),
        "x": np.asarray(res.x, dtype=float),
        "jacobian": known(res.x),
    }


def fit_differential_evolution(tracker: Tracker, p: int, seed: int) -> dict[str, Any]:
    """scipy's differential evolution with its default settings over [0, 1]^p, capped by
    the budget; the optimum is the best point evaluated (no Jacobian)."""
    from scipy.optimize import differential_evolution  # when used, as in fit_least_squares

    try:
        res = differential_evolution(lambda x: tracker.evaluate(x)[1], [(0.0, 1.0)] * p, seed=seed)
        outcome = {"success": bool(res.success), "message": str(res.message)}
    except Budget:
        outcome = {"success": False, "message": "the simulation budget (max_evaluations) is spent"}
    return {**outcome, "x": tracker.best_x, "jacobian": None}
