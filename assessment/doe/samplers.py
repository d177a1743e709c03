"""Design of experiments: samplers over the box of the varied signal parameters.

Every sampler takes ``n`` (number of scenarios), ``bounds`` (shape (d, 2): one row [lo, hi] per
varied parameter, in its own unit) and a ``seed``, and returns an array of shape (n, d) whose
column j lies in [lo_j, hi_j]. The same seed gives the same array. A row with lo == hi gives a
constant column; d == 0 gives shape (n, 0). Sobol' and Halton come from scipy.stats.qmc (imported
when used: it costs a second of start-up); LHS and random use numpy's default generator. Unit-cube
samples are scaled by lo + (hi - lo) * x.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

METHODS = ("lhs", "sobol", "halton", "grid", "random")


def _check(n: int, bounds: np.ndarray) -> np.ndarray:
    """Bounds as a float array (d, 2) with lo <= hi, both finite; n >= 1."""
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a whole number >= 1, got {n!r}")
    b = np.asarray(bounds, dtype=float)
    if b.size == 0:
        b = b.reshape(0, 2)
    if b.ndim != 2 or b.shape[1] != 2:
        raise ValueError(f"bounds must have shape (d, 2), got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError("bounds must be finite")
    if np.any(b[:, 0] > b[:, 1]):
        raise ValueError(f"every lower bound must be <= its upper bound, got {b.tolist()}")
    return b


def _scale(unit: np.ndarray, b: np.ndarray) -> np.ndarray:
    # qmc.scale refuses lo == hi; a constant column is a legitimate (fixed) dimension here.
    return b[:, 0] + (b[:, 1] - b[:, 0]) * unit


def _engine(name: str, d: int, seed: int):
    # Imported here: scipy.stats takes twice as long to import as the whole pipeline (-X
    # importtime on the shared 2-core machine: 6.7-7.5 s against 2.9-3.2 s for
    # assessment.pipeline), and only these samplers need it (tests/assessment/test_boundary.py).
    from scipy.stats import qmc

    cls = getattr(qmc, name)
    rng = np.random.default_rng(seed)
    try:
        return cls(d, scramble=True, rng=rng)
    except TypeError:  # scipy < 1.15 names the argument ``seed``
        return cls(d, scramble=True, seed=rng)


def sample_lhs(n: int, bounds: np.ndarray, seed: int) -> np.ndarray:
    """Latin Hypercube: in every dimension exactly one point in each of the n equal strata."""
    b = _check(n, bounds)
    if b.shape[0] == 0:
        return np.empty((n, 0))
    rng = np.random.default_rng(seed)
    # Per dimension a random permutation of the n strata, and a uniform point inside each one.
    strata = rng.permuted(np.tile(np.arange(n), (b.shape[0], 1)), axis=1).T
    return _scale((strata + rng.random((n, b.shape[0]))) / n, b)


def sample_sobol(n: int, bounds: np.ndarray, seed: int) -> np.ndarray:
    """Scrambled Sobol' sequence, its first n points.

    The sequence is drawn to the next power of two (its balance holds there) and cut to n,
    which avoids scipy's warning for other n; the first n points are still well spread.
    """
    b = _check(n, bounds)
    if b.shape[0] == 0:
        return np.empty((n, 0))
    engine = _engine("Sobol", b.shape[0], seed)
    unit = engine.random_base2(max(0, math.ceil(math.log2(n))))[:n]
    return _scale(unit, b)


def sample_halton(n: int, bounds: np.ndarray, seed: int) -> np.ndarray:
    """Scrambled Halton sequence, its first n points."""
    b = _check(n, bounds)
    if b.shape[0] == 0:
        return np.empty((n, 0))
    return _scale(_engine("Halton", b.shape[0], seed).random(n), b)


def sample_random(n: int, bounds: np.ndarray, seed: int) -> np.ndarray:
    """Independent uniform points (numpy's default generator)."""
    b = _check(n, bounds)
    return _scale(np.random.default_rng(seed).random((n, b.shape[0])), b)


def grid_levels(n: int, d: int) -> int:
    """Levels per dimension of the full-factorial grid for about n points in d dimensions.

    k = max(1, floor(n ** (1/d))) (the 1e-9 guards against 64 ** (1/3) = 3.9999999999999996), so the
    grid has k ** d <= n points.
    """
    return max(1, math.floor(n ** (1.0 / d) + 1e-9)) if d else 1


def sample_grid(n: int, bounds: np.ndarray, seed: int = 0) -> np.ndarray:
    """Full-factorial grid: k levels per dimension, both bounds included (k == 1: midpoint).

    Returns k ** d rows (see :func:`grid_levels`), which may be FEWER than n: a grid cannot hit
    every n. Rows run with the last dimension fastest. For d == 0: n rows of shape (n, 0).
    ``seed`` is accepted for a uniform call signature and unused (a grid is deterministic).
    """
    del seed
    b = _check(n, bounds)
    d = b.shape[0]
    if d == 0:
        return np.empty((n, 0))
    k = grid_levels(n, d)
    if k == 1:
        levels = [np.array([(lo + hi) / 2.0]) for lo, hi in b]
    else:
        levels = [np.linspace(lo, hi, k) for lo, hi in b]
    mesh = np.meshgrid(*levels, indexing="ij")
    return np.column_stack([m.ravel() for m in mesh])


_SAMPLERS: dict[str, Callable[[int, np.ndarray, int], np.ndarray]] = {
    "lhs": sample_lhs,
    "sobol": sample_sobol,
    "halton": sample_halton,
    "grid": sample_grid,
    "random": sample_random,
}


def sample(method: str, n: int, bounds: np.ndarray, seed: int) -> np.ndarray:
    """Scenario parameters (n, d) by ``method`` (one of ``METHODS``); see the module docstring.

    ``grid`` may return fewer than n rows (:func:`sample_grid`).
    """
    try:
        sampler = _SAMPLERS[method]
    except KeyError:
        raise ValueError(f"unknown DOE method {method!r}; expected one of {METHODS}") from None
    return sampler(n, bounds, seed)
