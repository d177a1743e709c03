"""Sensitivity screening of candidate tuners before a calibration: the local effects from the
Jacobian the fit computes anyway (the default, no simulation of its own), Morris elementary
effects, or one-at-a-time over the bounds.

Both work on a function f of the tuners normalised to [0, 1]^k (0 at the low bound, 1 at the
high bound) that returns a vector (shape (m,)), or None when its simulation failed. In the
calibration f is the vector of scaled simulated outputs sqrt(w_g / n_g) y_g / span_g of every
goal g (the residuals without the measured values), so the norm of a change of f is
sqrt(sum_g w_g RMS(change of y_g)^2 / span_g^2): for one goal, the NRMSE (eq. 5, normalised by
the range of the measured values) between the two simulations.

Morris: ``trajectories`` (r) random paths over a grid of ``levels`` (p, even) values per tuner
with the jump delta = p / (2 (p - 1)); each path starts at a random grid point and moves every
tuner once, in random order and direction, by delta: k + 1 simulations per path, r (k + 1) in
all. The elementary effect of tuner i on a path is the vector EE_i = (f(x + d e_i) - f(x)) / d
(d = +-delta), the change of f per whole range of the tuner. Per tuner:

- mu* = mean over paths of |EE_i| (the norm): the size of the tuner's effect;
- sigma = sqrt(sum_j |EE_i,j - mean_j EE_i|^2 / (r - 1)): how much the effect changes over the
  space (interactions or nonlinearity); for a scalar f both are Morris's own mu* and sigma.

One-at-a-time: each tuner at its low and at its high bound with the others at the given point;
EE_i = f(high) - f(low), mu* = |EE_i| and sigma None (one effect per tuner says nothing about
its spread). 2 k simulations.

Jacobian: the forward-difference Jacobian J of f at the start (the fit's first, k + 1
simulations that the fit uses too); EE_i = J_i, the change of f per whole range of tuner i
there, mu* = |J_i| and sigma None. It ranks the tuners where the fit starts, not over the
space: Morris says more about a tuner whose effect changes over its bounds, at r (k + 1)
simulations.

Paths whose simulations failed are left out of a tuner's effects (counted as ``failed``); a
tuner without one effect has mu* None and ranks last. Ranks are 1 for the largest mu*.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

Function = Callable[[np.ndarray], "np.ndarray | None"]
Progress = Callable[[dict], None]

METHODS = ("jacobian", "morris", "one_at_a_time")


def grid_delta(levels: int) -> float:
    """The Morris jump p / (2 (p - 1)) for p (even, >= 2) grid levels over [0, 1]."""
    if levels < 2 or levels % 2:
        raise ValueError(f"levels must be an even number >= 2, not {levels}")
    return levels / (2.0 * (levels - 1))


def trajectory(k: int, levels: int, rng: np.random.Generator) -> tuple[np.ndarray, list]:
    """One Morris path: the k + 1 points (shape (k + 1, k)) and the moves [(tuner, d)]."""
    delta = grid_delta(levels)
    grid = np.arange(levels) / (levels - 1)
    low = grid[grid <= 1.0 - delta + 1e-12]  # start points of an upward move
    signs = rng.choice([-1.0, 1.0], size=k)
    x = rng.choice(low, size=k) + np.where(signs < 0, delta, 0.0)
    points, moves = [x.copy()], []
    for i in rng.permutation(k):
        x[i] += signs[i] * delta
        points.append(x.copy())
        moves.append((int(i), float(signs[i] * delta)))
    return np.array(points), moves


def morris(
    f: Function,
    k: int,
    *,
    trajectories: int = 10,
    levels: int = 4,
    seed: int = 0,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Morris screening of f over [0, 1]^k (module doc). Returns {"mu_star", "sigma"}
    (lists of k, None where a tuner has no effect to show), "simulations", "failed"."""
    rng = np.random.default_rng(seed)
    effects: list[list[np.ndarray]] = [[] for _ in range(k)]
    failed = 0
    total = trajectories * (k + 1)
    for j in range(trajectories):
        points, moves = trajectory(k, levels, rng)
        before = f(points[0])
        _report(progress, j * (k + 1) + 1, total)
        for n, (i, d) in enumerate(moves, start=1):
            after = f(points[n])
            _report(progress, j * (k + 1) + n + 1, total)
            if before is None or after is None:
                failed += 1
            else:
                effects[i].append((np.asarray(after) - np.asarray(before)) / d)
            before = after
    mu_star, sigma = zip(*(_statistics(e) for e in effects), strict=True) if k else ((), ())
    return {
        "mu_star": list(mu_star),
        "sigma": list(sigma),
        "simulations": total,
        "failed": failed,
    }


def one_at_a_time(
    f: Function, x0: Sequence[float], *, progress: Progress | None = None
) -> dict[str, Any]:
    """Each tuner at 0 and at 1 (its bounds), the others at x0 (normalised). Returns as
    :func:`morris`, sigma None for every tuner."""
    x0 = np.clip(np.asarray(x0, dtype=float), 0.0, 1.0)
    k = x0.size
    mu_star, failed = [], 0
    for i in range(k):
        ends = []
        for end in (0.0, 1.0):
            x = x0.copy()
            x[i] = end
            ends.append(f(x))
            _report(progress, 2 * i + len(ends), 2 * k)
        if ends[0] is None or ends[1] is None:
            failed += 1
            mu_star.append(None)
        else:
            mu_star.append(float(np.linalg.norm(np.asarray(ends[1]) - np.asarray(ends[0]))))
    return {"mu_star": mu_star, "sigma": [None] * k, "simulations": 2 * k, "failed": failed}


def local(jac: np.ndarray) -> dict[str, Any]:
    """The local effects of the tuners from the Jacobian of f at a point (shape (m, k), per
    whole range of each tuner): mu*_i = |J_i|, the norm of column i; sigma None."""
    jac = np.asarray(jac, dtype=float)
    k = jac.shape[1]
    mu_star = [float(v) for v in np.linalg.norm(jac, axis=0)]
    return {"mu_star": mu_star, "sigma": [None] * k, "simulations": 0, "failed": 0}


def _statistics(effects: list[np.ndarray]) -> tuple[float | None, float | None]:
    if not effects:
        return None, None
    e = np.array([np.atleast_1d(x) for x in effects], dtype=float)
    mu_star = float(np.mean(np.linalg.norm(e, axis=1)))
    if len(effects) < 2:
        return mu_star, None
    spread = np.sum((e - e.mean(axis=0)) ** 2) / (len(effects) - 1)
    return mu_star, float(math.sqrt(spread))


def _report(progress: Progress | None, done: int, total: int) -> None:
    if progress:
        progress({"phase": "screening", "done": done, "total": total})


def ranking(names: Sequence[str], outcome: dict[str, Any]) -> list[dict[str, Any]]:
    """[{"name", "mu_star", "sigma", "relative" (mu* / the largest mu*), "rank"}], largest
    mu* first; tuners without a mu* last, in the given order."""
    rows = [
        {"name": n, "mu_star": m, "sigma": s}
        for n, m, s in zip(names, outcome["mu_star"], outcome["sigma"], strict=True)
    ]
    rows.sort(key=lambda r: -r["mu_star"] if r["mu_star"] is not None else math.inf)
    top = max((r["mu_star"] for r in rows if r["mu_star"] is not None), default=0.0)
    for rank, r in enumerate(rows, start=1):
        r["relative"] = r["mu_star"] / top if top > 0 and r["mu_star"] is not None else None
        r["rank"] = rank
    return rows


def screen(
    f: Function,
    names: Sequence[str],
    x0: Sequence[float],
    options: dict[str, Any],
    *,
    progress: Progress | None = None,
    jac: np.ndarray | None = None,
) -> dict[str, Any]:
    """The screening the options ask for ({"method", "trajectories", "levels", "seed"}):
    {"method", "simulations", "failed", "trajectories", "levels", "seed", "tuners": ranking}.
    "jacobian" (the default) ranks by the columns of ``jac``, the Jacobian of f at x0 that
    the caller computed (its ``options["simulations"]``, those of the fit's first
    Jacobian)."""
    method = options.get("method", "jacobian")
    if method == "jacobian":
        if jac is None:
            raise ValueError("the jacobian screening needs the Jacobian at the start")
        outcome = {**local(jac), "simulations": int(options.get("simulations", 0))}
        detail = {}
    elif method == "morris":
        r, p, seed = options["trajectories"], options["levels"], options["seed"]
        outcome = morris(f, len(names), trajectories=r, levels=p, seed=seed, progress=progress)
        detail = {"trajectories": r, "levels": p, "seed": seed}
    elif method == "one_at_a_time":
        outcome = one_at_a_time(f, x0, progress=progress)
        detail = {}
    else:
        raise ValueError(f"screening method must be one of {', '.join(METHODS)}, not {method!r}")
    return {
        "method": method,
        "simulations": outcome["simulations"],
        "failed": outcome["failed"],
        **detail,
        "tuners": ranking(names, outcome),
    }


def below(rows: Sequence[dict[str, Any]], threshold: float | None) -> list[str]:
    """Names whose mu* is below ``threshold`` times the largest mu* (none when threshold is
    None); a tuner without a mu* is never dropped (its simulations failed, not its effect)."""
    if threshold is None:
        return []
    return [r["name"] for r in rows if r["relative"] is not None and r["relative"] < threshold]


def lines(rows: Sequence[dict[str, Any]] | None) -> list[str]:
    """The screening as text lines for the command line: rank, name, mu*, sigma, stage."""
    out = []
    for r in rows or []:
        sigma = "-" if r["sigma"] is None else f"{r['sigma']:.3g}"
        mu = "failed" if r["mu_star"] is None else f"{r['mu_star']:.3g}"
        stage = f" [{r['stage']}]" if r.get("stage") else ""
        out.append(f"screening{stage} {r['rank']}. {r['name']}: mu* {mu}, sigma {sigma}")
    return out
