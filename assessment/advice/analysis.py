"""Assessment over numbers: eta, worst cases, the cluster of optimal parameters, vendor terms.

Pure functions; nothing here simulates. Units: Kp in %/K, Ti and Td in s, KPIs in the units of
:mod:`assessment.advice.kpi`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: KPIs at or below this are "zero" for eta and improvement (a perfect run on the sample grid).
ZERO_KPI = 1e-12


def eta(kpi_opt: float, kpi_tested: float) -> float:
    """The index eta = KPI_opt / KPI_tested (paper eq. 3): 1 = as good as the optimal PID.

    The raw ratio, not clipped: it may exceed 1 slightly where the tested controller is as good
    as the best the optimiser found (the optimiser stops near, not at, the optimum). Both KPIs
    ~0 (<= ZERO_KPI) gives 1.0; only the tested one ~0 gives inf; a NaN gives NaN.
    """
    kpi_opt, kpi_tested = float(kpi_opt), float(kpi_tested)
    if math.isnan(kpi_opt) or math.isnan(kpi_tested):
        return math.nan
    if kpi_opt < 0 or kpi_tested < 0:
        raise ValueError(f"KPIs are not negative, got {kpi_opt!r} and {kpi_tested!r}")
    if kpi_tested <= ZERO_KPI:
        return 1.0 if kpi_opt <= ZERO_KPI else math.inf
    return kpi_opt / kpi_tested


def _usable(value: float | None) -> bool:
    return value is not None and not math.isnan(value)


def select_worst_cases(
    etas: Sequence[float | None], *, count: int, eta_below: float | None = None
) -> list[int]:
    """Indices of the worst scenarios, ascending eta (ties: lower index first).

    The ``count`` lowest etas, plus every eta < ``eta_below`` when that is set. Failed
    scenarios (None) and NaN etas are skipped.
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count!r}")
    ranked = sorted((i for i, v in enumerate(etas) if _usable(v)), key=lambda i: (etas[i], i))
    chosen = set(ranked[:count])
    if eta_below is not None:
        chosen.update(i for i in ranked if etas[i] < eta_below)
    return [i for i in ranked if i in chosen]


def eta_statistics(etas: Sequence[float | None]) -> dict[str, float | None]:
    """mean, median, min, max of the usable etas (None and NaN skipped); None when there are none.

    An infinite eta (tested KPI zero) is left out of the mean, which it would make infinite.
    """
    values = np.array([v for v in etas if _usable(v)], dtype=float)
    if values.size == 0:
        return {"mean": None, "median": None, "min": None, "max": None}
    finite = values[np.isfinite(values)]
    return {
        "mean": float(np.mean(finite)) if finite.size else None,
        "median": float(np.median(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
    }


@dataclass(frozen=True)
class ParameterCluster:
    """The centre and spread of a set of optimal PID parameters.

    kp, ti, td: the centre (%/K, s, s). *_range: the interquartile range (25th, 75th
    percentile) of each parameter. members: the indices the rows came from (scenarios).
    """

    kp: float
    ti: float
    td: float
    kp_range: tuple[float, float]
    ti_range: tuple[float, float]
    td_range: tuple[float, float]
    members: list[int]

    def to_dict(self) -> dict:
        data = asdict(self)
        for key in ("kp_range", "ti_range", "td_range"):
            data[key] = list(data[key])
        return data


def cluster_parameters(
    params: np.ndarray, *, indices: Sequence[int] | None = None
) -> ParameterCluster:
    """The cluster of optimal parameters, rows [kp, ti, td] (shape (m, 3)).

    Centre: the median of log(Kp) and of log(Ti), taken back with exp, and the plain median of
    Td. Kp and Ti are searched and spread on a log scale (factors matter, not differences), and
    Td is often 0, which has no log. With an odd m this is the ordinary median; with an even m
    it is the geometric mean of the two middle values, not their arithmetic mean. The median
    rather than the mean keeps one odd optimum from pulling the suggestion. Spread: the
    interquartile range of each parameter (quantiles do not depend on the log).
    Rows with a non-finite value or Kp, Ti <= 0 are dropped; members lists the rows kept (by
    ``indices`` if given, else row numbers). No row left raises ValueError.
    """
    p = np.asarray(params, dtype=float).reshape(-1, 3)
    ids = list(range(p.shape[0])) if indices is None else [int(i) for i in indices]
    if len(ids) != p.shape[0]:
        raise ValueError(f"{len(ids)} indices for {p.shape[0]} rows")
    keep = np.all(np.isfinite(p), axis=1) & (p[:, 0] > 0) & (p[:, 1] > 0)
    p = p[keep]
    if p.shape[0] == 0:
        raise ValueError("no usable parameter set to cluster")

    def iqr(column: np.ndarray) -> tuple[float, float]:
        low, high = np.percentile(column, [25.0, 75.0])
        return float(low), float(high)

    return ParameterCluster(
        kp=float(np.exp(np.median(np.log(p[:, 0])))),
        ti=float(np.exp(np.median(np.log(p[:, 1])))),
        td=float(np.median(p[:, 2])),
        kp_range=iqr(p[:, 0]),
        ti_range=iqr(p[:, 1]),
        td_range=iqr(p[:, 2]),
        members=[i for i, k in zip(ids, keep, strict=True) if k],
    )


def improvement(kpi_before: float, kpi_after: float) -> float:
    """Relative KPI improvement 1 - after / before (0.85 = 85 % lower KPI; negative = worse).

    Both ~0 (<= ZERO_KPI): 0.0; only ``before`` ~0, or a NaN: NaN (no relative change exists).
    """
    before, after = float(kpi_before), float(kpi_after)
    if math.isnan(before) or math.isnan(after):
        return math.nan
    if before <= ZERO_KPI:
        return 0.0 if after <= ZERO_KPI else math.nan
    return 1.0 - after / before


def derivative_negligible(kpi_with_td: float, kpi_without_td: float, *, tolerance: float) -> bool:
    """True when dropping Td raises the KPI by less than ``tolerance`` (a fraction, e.g. 0.02).

    The paper sets Td to 0 where its impact is low; this is that test on two KPI values.
    """
    if math.isnan(kpi_with_td) or math.isnan(kpi_without_td):
        return False
    if kpi_with_td <= ZERO_KPI:
        return kpi_without_td <= ZERO_KPI
    return (kpi_without_td - kpi_with_td) / kpi_with_td < tolerance


def vendor_terms(kp: float, ti: float | None, td: float, *, u_range: float = 100.0) -> dict:
    """PID parameters in the terms building-automation vendors use.

    kp: gain (%/K); ti: integral time (s), None for no integral action; td: derivative time (s);
    u_range: the span of the output (%), 100 for 0-100 %.
    Returns xp: proportional band (K), the error that moves the output over its whole span,
    u_range / kp; tn: reset time (s) = ti; tv: derivative time (s) = td; kp (%/K); ki: integral
    gain kp / ti (%/(K s)), None without integral action; kd: derivative gain kp * td (% s/K).
    """
    if not kp > 0:
        raise ValueError(f"kp must be > 0, got {kp!r}")
    return {
        "xp": u_range / kp,
        "tn": None if ti is None else float(ti),
        "tv": float(td),
        "kp": float(kp),
        "ki": None if ti is None else kp / ti,
        "kd": kp * td,
    }


def eta_of(row: Mapping[str, Any] | None, kpi_opt: float) -> float:
    """eta of one run against the scenario's optimum: 0 for a failed or diverged run."""
    value = None if row is None else row.get("kpi")
    if value is None or not math.isfinite(value):
        return 0.0
    return eta(kpi_opt, value)
