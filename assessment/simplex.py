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
    if adaptive and n > 0:
        rho, chi, psi, sigma = 1.0, 1.0 + 2.0 / n, 0.75 - 1.0 / (2.0 * n), 1.0 - 1.0 / n
    else:
        rho, chi, psi, sigma = 1.0, 2.0, 0.5, 0.5
    nfev = 0

    def call(x: np.ndarray, limit: float = np.inf) -> float:
        nonlocal nfev
        nfev += 1
        return float(f(x, limit) if bounded else f(x))

    fsim = np.empty(n + 1)
    for i in range(n + 1):
        if nfev >= maxfev:
            fsim[i:] = np.inf
            break
        fsim[i] = call(sim[i])
    converged = False
    while nfev < maxfev:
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
            if nfev >= maxfev:
                sim[-1], fsim[-1] = xr, fr
                break
            xe = np.clip((1 + rho * chi) * centroid - rho * chi * worst, lo, hi)
            fe = call(xe, fr)
            sim[-1], fsim[-1] = (xe, fe) if fe < fr else (xr, fr)
            continue
        if fr < fsim[-2]:
            sim[-1], fsim[-1] = xr, fr
            continue
        if nfev >= maxfev:
            break
        if fr < fsim[-1]:  # outside contraction
            xc = np.clip((1 + psi * rho) * centroid - psi * rho * worst, lo, hi)
            fc = call(xc, fr)
            if fc <= fr:
                sim[-1], fsim[-1] = xc, fc
                continue
        else:  # inside contraction
            xc = np.clip((1 - psi) * centroid + psi * worst, lo, hi)
            fc = call(xc, fsim[-1])
            if fc < fsim[-1]:
                sim[-1], fsim[-1] = xc, fc
                continue
        # shrink towards the best vertex
        for i in range(1, n + 1):
            if nfev >= maxfev:
                break
            p = np.clip(sim[0] + sigma * (sim[i] - sim[0]), lo, hi)
            fsim[i] = call(p)
            sim[i] = p
    best = int(np.argmin(fsim))
    return SimplexResult(x=sim[best].copy(), fun=float(fsim[best]), nfev=nfev, converged=converged)
