"""How well the data fix the fitted tuners: standard errors, correlations and the condition
number from the Jacobian of the residuals at the optimum.

The Jacobian J (shape (m, p)) is taken in the normalised tuners x in [0, 1] (0 at the low
bound, 1 at the high bound), where every column has the size of the tuner's effect over its
bounds, whatever its unit (W, s, m3/s). Its columns are scaled to unit norm (Js = J / n) and
Js = U S V^T is decomposed; the covariance of the scaled tuners is s^2 V S^-2 V^T with
s^2 = sum r^2 / (m - p), and it is scaled back to the FMU's units by the column norms and
the widths of the bounds: cov_p = cov_s / (n n^T) * (w w^T). The correlation is the same in
every scaling and is read off cov_s.

Taking (J^T J)^-1 in the FMU's units instead mixes columns whose sizes differ by the ratio of
the units (a heat flow in W against a volume flow in m3/s: 1e8), and a pseudo-inverse's
cutoff then drops the direction of the large-valued tuner: its standard error comes out
orders of magnitude too small and its correlations +-1. A direction of Js whose singular
value is below ``RANK_CUTOFF`` of the largest is one the data cannot fix at all: every tuner
with a share of it above ``SHARE`` gets an infinite standard error (not identifiable), the
rest keep the covariance of the directions the data do fix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

RANK_CUTOFF = 1e-8  # singular value of the unit-column Jacobian, relative to the largest
SHARE = 1e-3  # |V_ik| of a tuner in a direction below the cutoff that leaves it unfixed


def scaled_covariance(
    jac: np.ndarray, residuals: np.ndarray, widths: Sequence[float]
) -> tuple[np.ndarray, np.ndarray, float]:
    """(covariance in the FMU's units, shape (p, p); correlation, shape (p, p); condition
    number of the unit-column Jacobian) from the Jacobian in normalised tuners (shape (m, p))
    and the residuals at the optimum (shape (m,)). A tuner the goals do not change with, or
    one in a direction the data cannot fix, has an infinite variance and zero correlations."""
    jac = np.asarray(jac, dtype=float)
    m, p = jac.shape
    widths = np.asarray(widths, dtype=float)
    r = np.asarray(residuals, dtype=float)
    s2 = float(r @ r) / max(m - p, 1)
    norms = np.linalg.norm(jac, axis=0)
    live = np.flatnonzero(norms > 0)
    cov_s = np.zeros((p, p))
    free = np.zeros(p, dtype=bool)
    free[norms == 0] = True
    cond = math.inf if live.size < p else 1.0
    if live.size:
        _, sv, vt = np.linalg.svd(jac[:, live] / norms[live], full_matrices=False)
        kept = sv > RANK_CUTOFF * sv[0]
        v = vt.T
        inner = (v[:, kept] / sv[kept] ** 2) @ v[:, kept].T
        cov_s[np.ix_(live, live)] = s2 * inner
        unfixed = np.any(np.abs(v[:, ~kept]) > SHARE, axis=1) if (~kept).any() else []
        free[live[np.asarray(unfixed, dtype=bool)]] = True
        if live.size == p:
            cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    scale = widths / np.where(norms > 0, norms, 1.0)
    cov = cov_s * np.outer(scale, scale)
    sd = np.sqrt(np.clip(np.diag(cov_s), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov_s / np.outer(sd, sd)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    for i in np.flatnonzero(free):
        cov[i, :] = cov[:, i] = 0.0
        cov[i, i] = math.inf
        corr[i, :] = corr[:, i] = 0.0
    np.fill_diagonal(corr, 1.0)
    return cov, np.clip(corr, -1.0, 1.0), cond


def uncertainty(
    tuners: Sequence,
    values: dict[str, float],
    x: np.ndarray,
    r0: np.ndarray,
    jac: np.ndarray,
    *,
    tolerance: float,
    n_se: float,
    max_corr: float,
) -> dict:
    """Per tuner its value, standard error (FMU unit), relative standard error, whether
    ``n_se`` standard errors stay within ``tolerance`` of its value (identifiable), the
    tuners it correlates with beyond ``max_corr`` and whether it ends on a bound; the
    correlation matrix, the condition number and the residuals' sigma. tuners: objects with
    name, low, high; x: the optimum normalised; r0, jac: residuals and Jacobian there."""
    widths = [t.high - t.low for t in tuners]
    cov, corr, cond = scaled_covariance(jac, r0, widths)
    m, p = np.shape(jac)
    s2 = float(np.asarray(r0) @ np.asarray(r0)) / max(m - p, 1)
    norms = np.linalg.norm(jac, axis=0)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    names = [t.name for t in tuners]
    rows = {}
    for i, t in enumerate(tuners):
        v = values[t.name]
        rse = float(se[i] / abs(v)) if v != 0 else math.inf
        partners = [names[j] for j in range(p) if j != i and abs(corr[i, j]) >= max_corr]
        weak = not (norms[i] > 0 and n_se * rse <= tolerance)
        rows[t.name] = {
            "value": v,
            "standard_error": float(se[i]) if math.isfinite(se[i]) else None,
            "relative_standard_error": rse if math.isfinite(rse) else None,
            "identifiable": not weak,
            "reason": _reason(norms[i], se[i], rse, n_se, tolerance, partners) if weak else None,
            "correlated_with": partners,
            "on_bound": bool(x[i] <= 1e-6 or x[i] >= 1 - 1e-6),
        }
    return {
        "tuners": rows,
        "correlation": {"names": names, "matrix": np.round(corr, 6).tolist()},
        "condition_number": cond if math.isfinite(cond) else None,
        "residual_sigma": math.sqrt(s2),
        "scaling": "normalised over the bounds, unit-norm columns; scaled back to FMU units",
    }


def _reason(norm, se, rse, n_se, tolerance, partners) -> str:
    if norm == 0:
        reason = "the goals do not change with it"
    elif not math.isfinite(se):
        reason = "the data cannot tell it from the other tuners (the Jacobian is singular)"
    else:
        reason = (
            f"{n_se:g} standard errors are {100 * n_se * rse:.2g} % of its value "
            f"(limit {100 * tolerance:g} %)"
        )
    if partners:
        reason += f"; correlated with {', '.join(partners)}"
    return reason
