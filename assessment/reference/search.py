"""The optimal reference PID of one scenario (paper eq. 4): min KPI over Kp, Ti, Td in bounds.

This module optimises a callable ``objective(kp, ti, td) -> KPI`` and knows nothing of FMUs: the
pipeline hands it a closure that runs one closed-loop simulation per call. Every call is one
simulation, so the budget (``max_evaluations``) is the cost.

The search runs in a normalised box: log(Kp) and log(Ti) (their effect is multiplicative: doubling
Kp from 1 to 2 %/K changes the loop as much as from 10 to 20, so a linear box would spend most
of its points at the large values), Td linear (its lower bound is usually 0).

Method ``auto``, in this order:

1. the caller's hints (the tested controller, tuning-rule gains of an identified plant model)
   and a seeded Latin Hypercube of about a tenth of the budget;
2. a rough Nelder-Mead run from the best point (tolerances that locate a basin, not polish it);
3. a rough run from the best point seen at a clearly different Ti: the KPI of these loops often
   has a second valley there (a slow integral with strong P and D against a fast integral);
4. the kick edge (below), with a fifth of the budget kept for it;
5. polishing from the best point with fresh, halving simplices for as long as they gain;
6. with ``stall``: past the budget, that polish goes on while it gains (``_extend``).

``nelder-mead`` skips the space filling and starts from the hints or the box centre;
``polish`` evaluates the hints and polishes the best of them as step 5 does;
``differential-evolution`` is scipy's (populations are expensive: a baseline, not the default).

The KPI of a saturating loop with clamping anti-windup is a fine staircase, not a smooth
surface: whether the integral runs on a given sample switches with the gains, and each switch
moves the KPI by up to a few per cent. Its best points are narrow; a local search ends on some
step near them.

The kick edge: with output limits, a setpoint step's proportional kick saturates the output for
every Kp above ``kp_edge`` = headroom / |step|. With clamping anti-windup the integral is frozen
from the first sample above the edge and runs one sample more below it, so the KPI jumps across
the edge, and the optimum often sits right on it. A simplex does not walk along such a cliff;
``auto`` keeps part of its budget for a search on the edge itself (Ti and Td at Kp = kp_edge)
when the best point lies on the saturating side, or else for a search of that side (Kp >=
kp_edge), which the descents from below may not have entered.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from assessment.advice.kpi import Partial
from assessment.doe import samplers as doe
from assessment.errors import SimulationError
from assessment.reference import simplex

Objective = Callable[[float, float, float], float]

PARAMS = ("kp", "ti", "td")
_LOG = {"kp": True, "ti": True, "td": False}


@dataclass(frozen=True)
class OptimizationResult:
    """The outcome of one reference optimisation.

    ``x`` = (kp, ti, td) in %/K, s, s; ``fun`` the KPI there; ``nfev`` points simulated;
    ``on_bound`` names the bounds the optimum sits on (e.g. "kp_upper"): the bounds may be too
    tight there. ``plant_model`` is the identified plant model the search started from, if any
    (set by the caller).
    """

    x: tuple[float, float, float]
    fun: float
    nfev: int
    success: bool
    message: str
    on_bound: list[str] = field(default_factory=list)
    plant_model: dict | None = None
    #: Simulations started (re-runs of an abandoned point too) and the windows they simulated
    #: together (an abandoned run counts its share): runs - windows is what abandonment saved.
    runs: int = 0
    windows: float = 0.0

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
            "plant_model": self.plant_model,
            "windows": self.windows,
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
        return np.array([self._unit(name, vals[name]) for name in self.free], dtype=float)

    def _unit(self, name: str, value: float) -> float:
        lo, hi = self.lo[name], self.hi[name]
        v = min(max(float(value), lo), hi)
        if _LOG[name]:
            return (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))
        return (v - lo) / (hi - lo)

    def just_above(self, name: str, value: float | None) -> float | None:
        """The unit coordinate just above ``value`` of the free parameter ``name``, the first
        coordinate (only Kp is asked for), or None if it is fixed or ``value`` is out of bounds."""
        if value is None or not self.free or self.free[0] != name:
            return None
        if not self.lo[name] < value < self.hi[name]:
            return None
        return self._unit(name, value * (1 + 1e-6))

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


# The extension of ``auto`` past its budget (``optimize_reference``'s ``stall``): a gain is a
# best value lower by STALL_GAIN than at the last gain; the polish may go on up to EXTEND times
# the budget.
STALL_GAIN = 1e-3
EXTEND = 3.0
# An abandoned run stops once its running KPI exceeds the limit by this share: the running sum
# and the KPI of the whole run are summed in different orders (a relative difference of about
# 1e-13 for these windows), so a run stopped past it is surely worse than the limit.
ABANDON_MARGIN = 1e-9
# Space-filling points need their exact value only if they may become the best (or the best
# of another basin, which ``best_elsewhere`` re-runs when needed): they run up to this
# multiple of the best value so far.
FILL_LIMIT = 2.0


class _Counter:
    """Counts and caches evaluations, remembers the best, stops at the budget.

    ``nfev`` counts distinct points, the budget (or, with ``in_windows``, the simulated
    windows: an abandoned run costs its share, so the savings buy more points); with
    ``abandon`` the objective is called
    with a limit and may return a ``Partial`` (kept in the cache as a lower bound): a point
    asked for again with a higher limit than its bound runs again, which costs a simulation but
    no budget, so the search visits the same points in the same order as without it.
    """

    def __init__(
        self,
        objective: Objective,
        box: _Box,
        budget: int,
        abandon: bool = False,
        in_windows: bool = False,
    ):
        self.objective, self.box, self.budget, self.abandon = objective, box, budget, abandon
        self.in_windows = in_windows
        self.nfev = 0
        self.runs = 0
        self.windows = 0.0
        self.cache: dict[tuple, float] = {}
        self.points: dict[tuple, np.ndarray] = {}  # key -> the point first evaluated there
        self.best_s: np.ndarray | None = None
        self.best_f = math.inf
        self.converged = True  # whether the last simplex met its tolerances (not its budget)
        # The extension past the budget: (stall, windows at most) if asked for; the stall rule
        # is on while it runs (``_extend``).
        self.extension: tuple[float, float] | None = None
        self.stall: float | None = None
        self.stalled = False
        self._gain_f = math.inf
        self._gain_at = 0.0

    def best_elsewhere(self, distance: float, axis: int | None = None) -> np.ndarray | None:
        """The best point evaluated at least ``distance`` (max norm, or along ``axis``) from
        the best one (a lower bound that might be it is run again to the end first)."""

        def away(key: tuple) -> bool:
            d = np.abs(np.array(key) - self.best_s)
            return (d[axis] if axis is not None else np.max(d)) >= distance

        while True:
            far = [(f, key) for key, f in self.cache.items() if math.isfinite(f) and away(key)]
            if not far:
                return None
            f, key = min(far)
            if not isinstance(f, Partial):
                return np.array(key)
            self._run(self.points[key], key, math.inf)

    def _run(self, s: np.ndarray, key: tuple, limit: float) -> float:
        self.runs += 1
        try:
            if self.abandon and math.isfinite(limit):
                f = self.objective(*self.box.to_params(s), limit * (1 + ABANDON_MARGIN))
            else:
                f = self.objective(*self.box.to_params(s))
        except (ArithmeticError, ValueError):
            f = math.inf
        if isinstance(f, Partial):
            self.windows += f.fraction
        else:
            self.windows += 1.0
            f = float(f) if math.isfinite(f) else math.inf
        self.cache[key] = f
        return f

    def __call__(self, s: np.ndarray, limit: float = math.inf) -> float:
        """The objective at unit point ``s``; exact up to ``limit``: above it, inf may come
        back instead (with ``abandon``)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        key = tuple(np.round(s, 9))
        f = self.cache.get(key)
        if f is None:
            if self.spent >= self.budget or self._has_stalled():
                raise _Budget
            self.nfev += 1
            self.points[key] = s
            f = self._run(s, key, limit)
        elif isinstance(f, Partial) and not f > limit * (1 + ABANDON_MARGIN):
            f = self._run(self.points[key], key, limit)
        if isinstance(f, Partial):
            return math.inf
        if f < self.best_f:
            self.best_f, self.best_s = f, s.copy()
        if f < self._gain_f * (1 - STALL_GAIN):
            self._gain_f, self._gain_at = f, self.windows
        return f

    def start_stall_clock(self, stall: float) -> None:
        """The stall rule on from here: ``stall`` windows without a gain end the search."""
        self.stall = stall
        self._gain_f, self._gain_at = self.best_f, self.windows

    def _has_stalled(self) -> bool:
        """Whether the stall rule is on and ``stall`` simulated windows have passed without a
        gain of ``STALL_GAIN``."""
        if self.stall is None:
            return False
        self.stalled = self.windows - self._gain_at > self.stall
        return self.stalled

    def runners_up(self, n: int, distance: float) -> list[np.ndarray]:
        """The ``n`` best points (exact values only) each at least ``distance`` (max norm)
        from the best and from each other, best first."""
        chosen = [self.best_s]
        exact = [(f, k) for k, f in self.cache.items() if not isinstance(f, Partial)]
        for f, key in sorted(exact):
            if len(chosen) > n or not math.isfinite(f):
                break
            s = self.points[key]
            if all(np.max(np.abs(s - c)) >= distance for c in chosen):
                chosen.append(s)
        return chosen[1:]

    @property
    def spent(self) -> float:
        """What the budget has paid for: distinct points, or simulated windows."""
        return self.windows if self.in_windows else self.nfev

    def fill(self, s: np.ndarray) -> float:
        """A space-filling or start point: exact up to ``FILL_LIMIT`` times the best so far."""
        return self(s, FILL_LIMIT * self.best_f)


def scenario_objective(prep) -> Objective:
    """The reference's objective on a prepared scenario (``scenario.PreparedScenario``): the
    index KPI of the reference PID (kp, ti, td), one simulation; inf for gains that crash the
    model (simply a bad set). With ``limit`` it may stop early and give a ``Partial`` above
    it (see ``optimize_reference``'s ``abandon``)."""
    cfg = prep.cfg

    def objective(kp: float, ti: float, td: float, limit: float | None = None) -> float:
        try:
            return prep.index_value(cfg.reference_pid(kp, ti, td), limit=limit)
        except SimulationError:
            return math.inf

    return objective


def optimize_reference(
    objective: Objective,
    *,
    bounds: dict[str, Sequence[float]],
    method: str = "auto",
    max_evaluations: int = 150,
    seed: int = 0,
    hints: Sequence[Sequence[float]] = (),
    kp_edge: float | None = None,
    abandon: bool = False,
    budget_in_windows: bool = False,
    stall: float | None = None,
) -> OptimizationResult:
    """Minimise ``objective(kp, ti, td)`` within ``bounds`` {"kp": (lo, hi), "ti": .., "td": ..}.

    ``hints`` are (kp, ti, td) starting guesses (e.g. the tested controller), clipped into the
    bounds. ``kp_edge`` is the Kp above which the step's kick saturates the output (see the
    module's docstring), if known. Deterministic for a given seed. At most ``max_evaluations``
    distinct points.

    ``abandon``: early abandonment. ``objective(kp, ti, td, limit)`` is called with the value
    the search's next decision compares the point with, and may stop its simulation once the
    KPI exceeds it, returning a ``kpi.Partial``: the same points are visited in the same order
    and the same optimum found, with less simulated time (``runs``, ``windows`` of the result).
    Not for differential evolution. ``budget_in_windows`` (with ``abandon``, method
    ``auto``): the search as without it, then what abandonment saved (the budget less the
    windows simulated) goes to further descents (``nfev`` may then exceed
    ``max_evaluations``; ``windows`` does not, but for the run that crosses it).
    ``stall`` (method ``auto``): past the budget, the polish from the best point goes on while
    it gains, in simulated windows: it ends once ``stall`` windows pass without lowering the
    best value by ``STALL_GAIN``, when a restart gains nothing, or at ``EXTEND`` times the
    budget. A search that has settled spends a few windows more, one still finding better
    steps of the KPI's staircase goes on (``nfev`` and ``windows`` then exceed
    ``max_evaluations``). Up to the budget the search is the one without it.
    """
    box = _Box(bounds)
    abandon = abandon and method != "differential-evolution"
    count = _Counter(objective, box, max_evaluations, abandon)
    if stall is not None and method == "auto":
        count.extension = (float(stall), EXTEND * max_evaluations)
    if box.dim == 0:
        count(np.zeros(0))
        return _result(count, box, True, "all parameters fixed by their bounds")
    run = _METHODS.get(method)
    if run is None:
        raise ValueError(f"unknown reference method '{method}'")
    try:
        message = run(count, seed, hints, kp_edge, abandon and budget_in_windows)
    except _Budget:
        message = _spent(count)
    if not math.isfinite(count.best_f):
        return _result(count, box, False, "every simulation of the reference failed")
    return _result(count, box, True, message)


def _method_de(count: _Counter, seed: int, hints, kp_edge, savings: bool) -> str:
    _run_de(count, count.box, seed)
    return "differential evolution converged"


def _method_nm(count: _Counter, seed: int, hints, kp_edge, savings: bool) -> str:
    box = count.box
    for s in [box.to_unit(h) for h in hints] or [np.full(box.dim, 0.5)]:
        count.fill(s)
    _run_nm(count, count.best_s, count.budget)
    return "Nelder-Mead converged" if count.converged else _spent(count)


def _method_auto(count: _Counter, seed: int, hints, kp_edge, savings: bool) -> str:
    try:
        _run_auto(count, count.box, seed, hints, kp_edge)
        message = "converged" if count.converged else _spent(count)
    except _Budget:
        message = _spent(count)
    if savings:
        _spend_savings(count)
    if count.extension is not None and math.isfinite(count.best_f):
        message = _extend(count, message)
    return message


def _extend(count: _Counter, message: str) -> str:
    """Past the budget, the polish from the best point goes on while it gains (the KPI's
    best steps are narrow: a long polish from a good point finds the better ones), in simulated
    windows, until the stall rule, a restart that gains nothing, or the extension's end; the
    search's message with what it added."""
    stall, end = count.extension
    count.in_windows = True
    count.budget = end
    start = count.windows
    count.start_stall_clock(stall)
    try:
        _descend(count, end, size=0.05)
        why = "a restart gained nothing" if count.converged else f"at its end, {end:g} windows"
    except _Budget:
        why = (
            f"{count.stall:g} windows without a gain of {100 * STALL_GAIN:g} %"
            if count.stalled
            else f"at its end, {end:g} windows"
        )
    return (
        f"{message}; polished on while it gained: {count.windows - start:.1f} windows more ({why})"
    )


def _method_polish(count: _Counter, seed: int, hints, kp_edge, savings: bool) -> str:
    for h in hints:
        count.fill(count.box.to_unit(h))
    _descend(count, count.budget, size=0.05)
    return "polished"


#: The searches of ``optimize_reference`` by method name: each runs on the counter and gives
#: its message (the budget's ``_Budget`` may end any of them).
_METHODS: dict[str, Callable[..., str]] = {
    "differential-evolution": _method_de,
    "nelder-mead": _method_nm,
    "auto": _method_auto,
    "polish": _method_polish,
}


def _spent(count: _Counter) -> str:
    return (
        f"stopped at its budget of {count.budget} simulations ({count.nfev} run) before the "
        "last simplex converged"
    )


def _result(count: _Counter, box: _Box, success: bool, message: str) -> OptimizationResult:
    s = count.best_s if count.best_s is not None else np.full(box.dim, 0.5)
    return OptimizationResult(
        x=box.to_params(s),
        fun=count.best_f,
        nfev=count.nfev,
        success=success and math.isfinite(count.best_f),
        message=message,
        on_bound=box.on_bound(s),
        runs=count.runs,
        windows=count.windows,
    )


# Share of the budget that ``auto`` keeps for the search on the kick edge.
EDGE_SHARE = 0.2
# Tolerances of the exploring runs: a basin located to about 1 %, not polished.
ROUGH = {"xatol": 1e-2, "fatol": 1e-3}
# How far (in the unit box: along Ti, or max norm if Ti is fixed) a point has to lie from the
# optimum to count as another basin.
DISTINCT = 0.25


def _run_auto(
    count: _Counter,
    box: _Box,
    seed: int,
    hints: Sequence[Sequence[float]],
    kp_edge: float | None,
) -> None:
    # Space filling: enough points to land in the right basin, few enough to leave the simplex
    # most of the budget (about a tenth of it, at least 3 per free dimension).
    n0 = max(3 * box.dim, count.budget // 10)
    for h in hints:
        count.fill(box.to_unit(h))
    for s in doe.sample_lhs(n0, np.tile([0.0, 1.0], (box.dim, 1)), seed):
        count.fill(s)
    edge = box.just_above("kp", kp_edge)
    reserve = int(EDGE_SHARE * count.budget) if edge is not None else 0
    _run_nm(count, count.best_s, count.budget - reserve, size=0.15, **ROUGH)
    # Before polishing, a second basin: a descent from the best point seen at another Ti (the
    # landscape often holds a second valley there).
    if count.spent < count.budget - reserve:
        axis = box.free.index("ti") if "ti" in box.free else None
        far = count.best_elsewhere(DISTINCT, axis)
        if far is not None:
            _run_nm(count, far, count.budget - reserve, size=0.1, **ROUGH)
    if edge is not None:
        if count.best_s[0] >= edge:
            _search_edge(count, edge, count.budget)
        else:
            _search_above(count, edge, count.budget)
    _descend(count, count.budget, size=0.05)


# Distance (max norm, unit box) between the runners-up that the saved windows descend from.
RUNNER_UP = 0.03


def _spend_savings(count: _Counter) -> None:
    """The budget in windows from here on: what early abandonment saved goes to small descents
    from the two next-best distinct points, then a polish from the best. The KPI's best
    points are narrow steps; the runners-up often sit next to a better one."""
    count.in_windows = True
    try:
        for start in count.runners_up(2, RUNNER_UP):
            _run_nm(count, start, count.budget, size=RUNNER_UP)
        _descend(count, count.budget, size=RUNNER_UP)
    except _Budget:
        pass


def _descend(count: _Counter, until: int, *, size: float) -> None:
    """Nelder-Mead from the best point until ``until`` evaluations; restarted from the optimum
    with a fresh simplex of half the size for as long as a restart gains."""
    while count.spent < until:
        before = count.best_f
        _run_nm(count, count.best_s, until, size=size)
        if not count.best_f < before * (1 - 1e-3):
            break
        size /= 2


def _search_edge(count: _Counter, edge: float, until: int) -> None:
    """Nelder-Mead over the other free parameters (Ti, Td) with Kp held on the kick edge."""
    if count.box.dim == 1:
        count(np.array([edge]))
        return
    _run_nm(count, count.best_s[1:], until, size=0.05, on=lambda q: np.concatenate(([edge], q)))


def _search_above(count: _Counter, edge: float, until: int) -> None:
    """Nelder-Mead on the saturating side of the kick edge (Kp >= kp_edge), from the best
    point moved onto the edge: the side the first descent did not explore."""
    lo = np.zeros(count.box.dim)
    lo[0] = edge
    _run_nm(count, np.maximum(count.best_s, lo), until, size=0.05, lo=lo)


def _run_nm(
    count: _Counter,
    start: np.ndarray | None,
    until: int,
    *,
    size: float = 0.15,
    on: Callable[[np.ndarray], np.ndarray] | None = None,
    lo: np.ndarray | None = None,
    xatol: float = 2e-3,
    fatol: float = 1e-4,
) -> None:
    """One Nelder-Mead run from ``start`` (unit coordinates) until ``until`` evaluations within
    [lo, 1] (lo = 0 by default); ``on`` maps its coordinates into the box when it searches a
    face of it."""
    d = count.box.dim if start is None else len(start)
    lo = np.zeros(d) if lo is None else lo
    start = np.full(d, 0.5) if start is None else np.clip(start, lo, 1.0)
    vertices = [start.copy()]
    for i in range(d):
        p = start.copy()
        # Step inwards at a bound so the simplex does not collapse onto the box face.
        p[i] = p[i] + size if p[i] + size <= 1.0 else max(p[i] - size, lo[i])
        vertices.append(p)
    scale = count.best_f if math.isfinite(count.best_f) and count.best_f > 0 else 1.0
    to_box = on or (lambda q: q)
    count.converged = simplex.minimize(
        lambda q, limit: count(to_box(q), limit * scale) / scale,
        np.array(vertices),
        lo=lo,
        hi=np.ones(d),
        maxfev=max(1, math.ceil(until - count.spent)),
        xatol=xatol,
        fatol=fatol,
        adaptive=d > 2,
        bounded=True,
    ).converged


def _run_de(count: _Counter, box: _Box, seed: int) -> None:
    from scipy import optimize  # only this baseline needs it: the engine starts without it

    optimize.differential_evolution(
        count,
        bounds=[(0.0, 1.0)] * box.dim,
        seed=seed,
        polish=True,
        maxiter=10_000,
        tol=1e-6,
    )
