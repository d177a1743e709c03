"""Two assessments side by side: per scenario (matched by index) and over the scenarios that
count in both (feasible and simulated in A and in B)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from webapp.assessments import results
from webapp.assessments.models import Assessment


@dataclass
class Row:
    """One scenario index: eta and the index KPI of A and B, their statuses, and the KPI
    reduction 1 - KPI_B / KPI_A where the scenario counts in both (None elsewhere)."""

    index: int
    status_a: str | None
    status_b: str | None
    eta_a: float | None
    eta_b: float | None
    kpi_a: float | None
    kpi_b: float | None
    change: float | None

    @property
    def counted(self) -> bool:
        return self.status_a == "ok" and self.status_b == "ok"


def _mean(values: list[float]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return sum(finite) / len(finite) if finite else None


def compare(a: Assessment, b: Assessment) -> dict:
    """{"rows": [Row], "kpi", "same_plan", "n_both", "eta_a", "eta_b", "change"}: the means are
    over the scenarios that count in both assessments."""
    rows_a = {r.index: r for r in results.light_rows(a)}
    rows_b = {r.index: r for r in results.light_rows(b)}
    kpi = (a.summary or {}).get("kpi") or "itae"
    out = []
    for i in sorted(set(rows_a) | set(rows_b)):
        ra, rb = rows_a.get(i), rows_b.get(i)
        oa = ra.outcome if ra else None
        ob = rb.outcome if rb else None
        ka = (ra.kpi_tested or {}).get(kpi) if ra else None
        kb = (rb.kpi_tested or {}).get(kpi) if rb else None
        row = Row(
            index=i,
            status_a=oa.status if oa else None,
            status_b=ob.status if ob else None,
            eta_a=ra.eta if oa and oa.counted else None,
            eta_b=rb.eta if ob and ob.counted else None,
            kpi_a=ka,
            kpi_b=kb,
            change=None,
        )
        if row.counted and ka and kb is not None and math.isfinite(ka) and math.isfinite(kb):
            row.change = 1.0 - kb / ka
        out.append(row)
    both = [r for r in out if r.counted]
    return {
        "rows": out,
        "kpi": kpi,
        "same_plan": bool(a.plan) and (a.plan or []) == (b.plan or []),
        "n_both": len(both),
        "n_excluded": len(out) - len(both),
        "eta_a": _mean([r.eta_a for r in both]),
        "eta_b": _mean([r.eta_b for r in both]),
        "change": _mean([r.change for r in both]),
    }


def default_pair(choices: list[Assessment]) -> tuple[int | None, int | None]:
    """The pair the drop-downs open with: the newest assessment as B and, as A, the one it was
    cloned from when that is a choice, else the next newest."""
    if not choices:
        return None, None
    b = choices[0]
    ids = [c.pk for c in choices]
    if b.cloned_from_id in ids:
        return b.cloned_from_id, b.pk
    return (choices[1].pk if len(choices) > 1 else None), b.pk
