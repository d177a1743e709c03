"""Bounded Nelder-Mead simplex search (the reference optimiser's local search).

Nelder and Mead's method with the usual coefficients (reflection 1, expansion 2, contraction
1/2, shrink 1/2) or, with ``adaptive``, Gao and Han's dimension-dependent ones, which keep the
simplex from collapsing in more than two dimensions. Every trial point is clipped into the box
[lo, hi], so a simplex that meets a bound slides along it.

It is here instead of scipy's so that the engine starts without importing scipy.optimize (a
third of a second per process), and because the reference needs only this much of it: a given
initial simplex, a budget and two stopping tolerances.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SimplexResult:
    x: np.ndarray
    fun: float
    nfev: int
    converged: bool


def minimize(
    f: Callable[[np.ndarray], float],
    simplex: np.ndarray,
    *,
    lo: np.ndarray,
    hi: np.ndarray,
    maxfev: int,
    xatol: float = 1e-4,
    fatol: float = 1e-4,
    adaptive: bool = False,
    bounded: bool = False,
) -> SimplexResult:
    """Minimise ``f`` from the initial ``simplex`` (n + 1 rows of n coordinates) within [lo, hi].

    Stops when every vertex lies within ``xatol`` (max norm) of the best and every value within
    ``fatol`` of the best value, or after ``maxfev`` calls of ``f``.

    ``bounded``: ``f`` is called as ``f(x, limit)`` and needs to be exact only up to ``limit``:
    where the value exceeds it, any value above ``limit`` (e.g. inf) gives the same search.
    The limit is the one value each decision compares the point with: the worst vertex for a
    reflection (a reflected point at least as bad as it is contracted away whatever its value)
    and an inside contraction (accepted only below it), the reflected value for an expansion
    (kept only below it) and an outside contraction (kept only at or below it); inf for the
    initial and shrunk vertices, whose values the simplex keeps.
    """
    sim = np.clip(np.array(simplex, dtype=float), lo, hi)
    n = sim.shape[1]
    if sim.shape[0] != n + 1:
        raise ValueError(f"the initial simplex needs {n + 1} points of {n} coordinates")
    rho, chi, psi, sigma = _coefficients(n, adaptive)
    call = _Budget(f, maxfev, bounded)
    fsim = _initial_values(call, sim)
    converged = False
    while not call.spent:
        order = np.argsort(fsim, kind="stable")
        sim, fsim = sim[order], fsim[order]
        if (
            np.max(np.abs(sim[1:] - sim[0])) <= xatol
            and np.max(np.abs(fsim[1:] - fsim[0])) <= fatol
        ):
            converged = True
            break
        centroid = sim[:-1].mean(axis=0)
        worst = sim[-1]
        xr = np.clip((1 + rho) * centroid - rho * worst, lo, hi)
        fr = call(xr, fsim[-1])
        if fr < fsim[0]:
            if call.spent:
                sim[-1], fsim[-1] = xr, fr
                break
            xe = np.clip((1 + rho * chi) * centroid - rho * chi * worst, lo, hi)
            fe = call(xe, fr)
            sim[-1], fsim[-1] = (xe, fe) if fe < fr else (xr, fr)
            continue
        if fr < fsim[-2]:
            sim[-1], fsim[-1] = xr, fr
            continue
        if call.spent:
            break
        if not _contracted(call, sim, fsim, centroid, fr, psi * rho, psi, lo, hi):
            _shrink(call, sim, fsim, sigma, lo, hi)
    best = int(np.argmin(fsim))
    return SimplexResult(
        x=sim[best].copy(), fun=float(fsim[best]), nfev=call.nfev, converged=converged
    )


def _coefficients(n: int, adaptive: bool) -> tuple[float, float, float, float]:
    """Reflection, expansion, contraction and shrink coefficients."""
    if adaptive and n > 0:
        return 1.0, 1.0 + 2.0 / n, 0.75 - 1.0 / (2.0 * n), 1.0 - 1.0 / n
    return 1.0, 2.0, 0.5, 0.5


class _Budget:
    """``f`` counted against ``maxfev``; called with the limit when it is bounded."""

    def __init__(self, f: Callable, maxfev: int, bounded: bool):
        self.f, self.maxfev, self.bounded, self.nfev = f, maxfev, bounded, 0

    def __call__(self, x: np.ndarray, limit: float = np.inf) -> float:
        self.nfev += 1
        return float(self.f(x, limit) if self.bounded else self.f(x))

    @property
    def spent(self) -> bool:
        return self.nfev >= self.maxfev


def _initial_values(call: _Budget, sim: np.ndarray) -> np.ndarray:
    """f at the initial vertices; inf for those beyond the budget."""
    fsim = np.empty(sim.shape[0])
    for i in range(sim.shape[0]):
        if call.spent:
            fsim[i:] = np.inf
            break
        fsim[i] = call(sim[i])
    return fsim


def _contracted(
    call: _Budget,
    sim: np.ndarray,
    fsim: np.ndarray,
    centroid: np.ndarray,
    fr: float,
    psi_rho: float,
    psi: float,
    lo: np.ndarray,
    hi: np.ndarray,
) -> bool:
    """Contract the worst vertex outside (the reflected value ``fr`` beat it) or inside;
    whether the contracted point was kept."""
    worst = sim[-1]
    if fr < fsim[-1]:  # outside contraction
        xc = np.clip((1 + psi_rho) * centroid - psi_rho * worst, lo, hi)
        fc = call(xc, fr)
        keep = fc <= fr
    else:  # inside contraction
        xc = np.clip((1 - psi) * centroid + psi * worst, lo, hi)
        fc = call(xc, fsim[-1])
        keep = fc < fsim[-1]
    if keep:
        sim[-1], fsim[-1] = xc, fc
    return bool(keep)


def _shrink(
    call: _Budget, sim: np.ndarray, fsim: np.ndarray, sigma: float, lo: np.ndarray, hi: np.ndarray
) -> None:
    """Shrink towards the best vertex (in place), within the budget."""
    for i in range(1, sim.shape[0]):
        if call.spent:
            break
        p = np.clip(sim[0] + sigma * (sim[i] - sim[0]), lo, hi)
        fsim[i] = call(p)
        sim[i] = p
