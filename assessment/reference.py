"""The optimal reference PID of one scenario (paper eq. 4): min KPI over Kp, Ti, Td in bounds.

This module optimises a callable ``objective(kp, ti, td) -> KPI`` and knows nothing of FMUs: the
pipeline hands it a closure that runs one closed-loop simulation per call. Every call is one
simulation, so the budget (``max_evaluations``) is the cost.

The search runs in a normalised box: log(Kp) and log(Ti) (their effect is multiplicative, and the
field notes show the log search behaving better), Td linear (its bound is usually 0). Method
``auto``: a seeded Latin Hypercube start plus the caller's hints, then bounded Nelder-Mead from the
best point, restarted with a fresh simplex while budget remains. ``nelder-mead`` skips the space
filling and starts from the hints or the box centre; ``differential-evolution`` is scipy's
(populations are expensive: a baseline, not the default).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from assessment import doe

Objective = Callable[[float, float, float], float]

PARAMS = ("kp", "ti", "td")
_LOG = {"kp": True, "ti": True, "td": False}


@dataclass(frozen=True)
class OptimizationResult:
    """The outcome of one reference optimisation.

    ``x`` = (kp, ti, td) in %/K, s, s; ``fun`` the KPI there; ``nfev`` simulations spent;
    ``on_bound`` names the bounds the optimum sits on (e.g. "kp_upper"): the bounds may be too
    tight there.
    """

    x: tuple[float, float, float]
    fun: float
    nfev: int
    success: bool
    message: str
    on_bound: list[str] = field(default_factory=list)

    @property
    def kp(self) -> float:
        return self.x[0]

    @property
    def ti(self) -> float:
        return self.x[1]

    @property
    def td(self) -> float:
        return self.x[2]

    def to_dict(self) -> dict:
        return {
            "kp": self.kp,
            "ti": self.ti,
            "td": self.td,
            "fun": _finite_or_none(self.fun),
            "nfev": self.nfev,
            "success": self.success,
            "message": self.message,
            "on_bound": list(self.on_bound),
        }


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


class _Box:
    """Maps the normalised unit box of the free parameters onto (kp, ti, td)."""

    def __init__(self, bounds: dict[str, Sequence[float]]):
        self.lo = {}
        self.hi = {}
        self.free: list[str] = []
        for name in PARAMS:
            lo, hi = (float(b) for b in bounds[name])
            if _LOG[name] and lo <= 0:
                raise ValueError(f"the lower bound of {name} must be > 0 for a log search")
            self.lo[name], self.hi[name] = lo, hi
            if hi > lo:
                self.free.append(name)

    @property
    def dim(self) -> int:
        return len(self.free)

    def to_params(self, s: np.ndarray) -> tuple[float, float, float]:
        s = np.clip(s, 0.0, 1.0)
        out = {n: self.lo[n] for n in PARAMS}
        for value, name in zip(s, self.free, strict=True):
            lo, hi = self.lo[name], self.hi[name]
            if _LOG[name]:
                out[name] = math.exp(math.log(lo) + value * (math.log(hi) - math.log(lo)))
            else:
                out[name] = lo + value * (hi - lo)
        return out["kp"], out["ti"], out["td"]

    def to_unit(self, x: Sequence[float]) -> np.ndarray:
        vals = dict(zip(PARAMS, x, strict=True))
        s = []
        for name in self.free:
            lo, hi = self.lo[name], self.hi[name]
            v = min(max(float(vals[name]), lo), hi)
            if _LOG[name]:
                s.append((math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)))
            else:
                s.append((v - lo) / (hi - lo))
        return np.array(s, dtype=float)

    def on_bound(self, s: np.ndarray, tol: float = 0.01) -> list[str]:
        out = []
        for value, name in zip(s, self.free, strict=True):
            if value <= tol:
                out.append(f"{name}_lower")
            elif value >= 1 - tol:
                out.append(f"{name}_upper")
        return out


class _Budget(Exception):
    """Raised inside the objective when the evaluation budget is spent."""


class _Counter:
    """Counts and caches evaluations, remembers the best, stops at the budget."""

    def __init__(self, objective: Objective, box: _Box, budget: int):
        self.objective, self.box, self.budget = objective, box, budget
        self.nfev = 0
        self.cache: dict[tuple, float] = {}
        self.best_s: np.ndarray | None = None
        self.best_f = math.inf

    def __call__(self, s: np.ndarray) -> float:
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        key = tuple(np.round(s, 9))
        if key in self.cache:
            return self.cache[key]
        if self.nfev >= self.budget:
            raise _Budget
        self.nfev += 1
        try:
            f = float(self.objective(*self.box.to_params(s)))
        except (ArithmeticError, ValueError):
            f = math.inf
        if not math.isfinite(f):
            f = math.inf
        self.cache[key] = f
        if f < self.best_f:
            self.best_f, self.best_s = f, s.copy()
        return f


def optimize_reference(
    objective: Objective,
    *,
    bounds: dict[str, Sequence[float]],
    method: str = "auto",
    max_evaluations: int = 150,
    seed: int = 0,
    hints: Sequence[Sequence[float]] = (),
) -> OptimizationResult:
    """Minimise ``objective(kp, ti, td)`` within ``bounds`` {"kp": (lo, hi), "ti": .., "td": ..}.

    ``hints`` are (kp, ti, td) starting guesses (e.g. the tested controller), clipped into the
    bounds. Deterministic for a given seed. At most ``max_evaluations`` objective calls.
    """
    box = _Box(bounds)
    count = _Counter(objective, box, max_evaluations)
    if box.dim == 0:
        count(np.zeros(0))
        return _result(count, box, True, "all parameters fixed by their bounds")
    try:
        if method == "differential-evolution":
            _run_de(count, box, seed)
            message = "differential evolution converged"
        elif method == "nelder-mead":
            starts = [box.to_unit(h) for h in hints] or [np.full(box.dim, 0.5)]
            for s in starts:
                count(s)
            _run_nm(count, box, count.best_s, max_evaluations)
            message = "Nelder-Mead converged"
        elif method == "auto":
            _run_auto(count, box, seed, hints)
            message = "converged"
        else:
            raise ValueError(f"unknown reference method '{method}'")
        success = True
    except _Budget:
        message, success = f"stopped at the budget of {max_evaluations} simulations", True
    if not math.isfinite(count.best_f):
        return _result(count, box, False, "every simulation of the reference failed")
    return _result(count, box, success, message)


def _result(count: _Counter, box: _Box, success: bool, message: str) -> OptimizationResult:
    s = count.best_s if count.best_s is not None else np.full(box.dim, 0.5)
    return OptimizationResult(
        x=box.to_params(s),
        fun=count.best_f,
        nfev=count.nfev,
        success=success and math.isfinite(count.best_f),
        message=message,
        on_bound=box.on_bound(s),
    )


def _run_auto(count: _Counter, box: _Box, seed: int, hints: Sequence[Sequence[float]]) -> None:
    # Space filling: enough points to land in the right basin, few enough to leave the simplex
    # most of the budget (about a tenth of it, at least 3 per free dimension).
    n0 = max(3 * box.dim, count.budget // 10)
    for h in hints:
        count(box.to_unit(h))
    for s in doe.sample_lhs(n0, np.tile([0.0, 1.0], (box.dim, 1)), seed):
        count(s)
    start, size = count.best_s, 0.15
    while count.nfev < count.budget:
        before = count.best_f
        _run_nm(count, box, start, count.budget, size=size)
        # A restart from the optimum with a fresh, smaller simplex; stop once it gains nothing.
        if not count.best_f < before * (1 - 1e-4):
            break
        start, size = count.best_s, size / 2


def _run_nm(
    count: _Counter, box: _Box, start: np.ndarray | None, budget: int, size: float = 0.15
) -> None:
    d = box.dim
    start = np.full(d, 0.5) if start is None else np.clip(start, 0.0, 1.0)
    simplex = [start.copy()]
    for i in range(d):
        p = start.copy()
        # Step inwards at a bound so the simplex does not collapse onto the box face.
        p[i] = p[i] + size if p[i] + size <= 1.0 else p[i] - size
        simplex.append(p)
    scale = count.best_f if math.isfinite(count.best_f) and count.best_f > 0 else 1.0
    optimize.minimize(
        lambda s: count(s) / scale,
        start,
        method="Nelder-Mead",
        bounds=[(0.0, 1.0)] * d,
        options={
            "initial_simplex": np.array(simplex),
            "maxfev": max(1, budget - count.nfev),
            "xatol": 2e-3,
            "fatol": 1e-4,
            "adaptive": d > 2,
        },
    )


def _run_de(count: _Counter, box: _Box, seed: int) -> None:
    optimize.differential_evolution(
        count,
        bounds=[(0.0, 1.0)] * box.dim,
        seed=seed,
        polish=True,
        maxiter=10_000,
        tol=1e-6,
    )
