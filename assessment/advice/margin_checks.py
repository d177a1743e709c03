"""A parameter set's robustness margins over the scenarios: gain margin, phase margin and Ms
on each scenario's identified FOPDT model (closed forms in ``assessment.advice.margins``), their worst
values, and how far they fall short of the suggestion's constraints."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from assessment.advice import margins
from assessment.advice.checks import Constraints, Gains


def margin_rows(
    x: Gains, models: Mapping[int, dict | None], *, derivative_filter: float, h: float
) -> dict[int, margins.Margins]:
    """The margins of (kp, ti, td) on each scenario's identified model (scenarios without a
    model are left out); the sampled loop's hold adds h/2 of delay."""
    out = {}
    for i, model in models.items():
        try:
            m = margins.margins_of(
                model,
                kp=x[0],
                ti=x[1],
                td=x[2],
                derivative_filter=derivative_filter,
                extra_delay=h / 2,
            )
        except (ValueError, ArithmeticError):
            m = None
        if m is not None:
            out[i] = m
    return out


def margin_summary(rows: Mapping[int, margins.Margins]) -> dict[str, Any]:
    """The worst margins over the scenarios: min_gain_margin, min_phase_margin (deg), max_ms,
    and how many models they come from."""
    if not rows:
        return {"min_gain_margin": None, "min_phase_margin": None, "max_ms": None, "n_models": 0}
    return {
        "min_gain_margin": min(m.gain_margin for m in rows.values()),
        "min_phase_margin": min(m.phase_margin for m in rows.values()),
        "max_ms": max(m.ms for m in rows.values()),
        "n_models": len(rows),
    }


def margin_violations(summary: Mapping[str, Any], cons: Constraints) -> list[str]:
    out = []
    gm, pm, ms = summary["min_gain_margin"], summary["min_phase_margin"], summary["max_ms"]
    if cons.min_gain_margin is not None and gm is not None and gm < cons.min_gain_margin:
        out.append(f"gain margin {gm:.2f} below {cons.min_gain_margin:g}")
    if cons.min_phase_margin is not None and pm is not None and pm < cons.min_phase_margin:
        out.append(f"phase margin {pm:.0f} deg below {cons.min_phase_margin:g} deg")
    if cons.max_ms is not None and ms is not None and ms > cons.max_ms:
        out.append(f"Ms {ms:.4g} above {cons.max_ms:g}")
    return out


def margin_excess(summary: Mapping[str, Any], cons: Constraints) -> float:
    total = 0.0
    gm, pm, ms = summary["min_gain_margin"], summary["min_phase_margin"], summary["max_ms"]
    if cons.min_gain_margin is not None and gm is not None:
        total += max(0.0, cons.min_gain_margin - gm) / cons.min_gain_margin
    if cons.min_phase_margin is not None and pm is not None:
        total += max(0.0, cons.min_phase_margin - pm) / max(cons.min_phase_margin, 1.0)
    if cons.max_ms is not None and ms is not None:
        total += max(0.0, ms - cons.max_ms) / cons.max_ms
    return total
