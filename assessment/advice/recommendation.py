"""The one rule that decides whether the suggestion is recommended, and what to say otherwise.

A parameter set is recommended only if

- it meets every constraint of ``suggestion.constraints`` on every feasible scenario (the
  margins on their identified models included),
- it passes every holdout point,
- the falsification search found no operating point where it breaks a constraint, and
- its verified mean improvement of the index KPI over the tested controller, over the feasible
  scenarios, exceeds ``suggestion.min_improvement`` (default ``MIN_IMPROVEMENT``): a set that
  changes control by less than that, or makes it worse, is not worth a change in the field.

Otherwise the advice is to keep the tested controller, and the results say which constraint
binds (the limits the best set found sits at or beyond) and what it costs (the best set's mean
change of the KPI), and which constraints the tested controller misses itself. Every surface
(the narrative, report.html, the pages, the API) reads ``recommended`` and ``action`` of the
summary's suggestion; none calls a set that is not recommended "suggested".
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from assessment.advice.checks import Constraints
from assessment.config.loading import Config

#: Verified mean improvement (fraction) a set must exceed to be recommended.
MIN_IMPROVEMENT = 0.05

#: A limit binds when the best set's worst value lies within this share of it (or beyond).
BINDING_SHARE = 0.05


def min_improvement(cfg: Config) -> float:
    """``suggestion.min_improvement`` of a config, or ``MIN_IMPROVEMENT``."""
    value = (cfg.data.get("suggestion") or {}).get("min_improvement")
    return MIN_IMPROVEMENT if value is None else float(value)


def constraint_values(report: Mapping[str, Any], cons: Constraints) -> list[dict[str, Any]]:
    """Each constraint of ``cons`` with the worst value of a set (``set_report``'s checks) over
    the scenarios: [{"constraint", "value", "limit", "slack"}], slack the share of the limit
    left (negative: broken). Oscillation is a yes/no check and has no slack."""
    checks = report.get("checks") or {}
    margins = checks.get("margins") or {}
    out = []
    pairs = (
        ("overshoot", checks.get("max_overshoot"), cons.max_overshoot, 1),
        (
            "reversals_per_hour",
            checks.get("max_reversals_per_hour"),
            cons.max_reversals_per_hour,
            1,
        ),
        ("gain_margin", margins.get("min_gain_margin"), cons.min_gain_margin, -1),
        ("phase_margin", margins.get("min_phase_margin"), cons.min_phase_margin, -1),
        ("ms", margins.get("max_ms"), cons.max_ms, 1),
    )
    for name, value, limit, sense in pairs:
        if limit is None or value is None:
            continue
        # sense +1: an upper limit (value <= limit); -1: a lower limit (value >= limit).
        slack = (limit - value) / abs(limit) if sense > 0 else (value - limit) / abs(limit)
        out.append({"constraint": name, "value": value, "limit": limit, "slack": slack})
    return out


def binding(report: Mapping[str, Any], cons: Constraints) -> list[dict[str, Any]]:
    """The constraints a set sits at (within ``BINDING_SHARE`` of the limit) or beyond,
    tightest first."""
    rows = [r for r in constraint_values(report, cons) if r["slack"] < BINDING_SHARE]
    return sorted(rows, key=lambda r: r["slack"])


_LABELS = {
    "overshoot": ("overshoot", "%", "<="),
    "reversals_per_hour": ("actuator reversals per hour", "", "<="),
    "gain_margin": ("gain margin", "", ">="),
    "phase_margin": ("phase margin", " deg", ">="),
    "ms": ("Ms", "", "<="),
}


def _limit_words(row: Mapping[str, Any]) -> str:
    label, unit, op = _LABELS[row["constraint"]]
    return f"{label} {op} {row['limit']:g}{unit}"


def _value_words(row: Mapping[str, Any]) -> str:
    label, unit, _ = _LABELS[row["constraint"]]
    return f"{label} {row['value']:.4g}{unit}"


def decide(
    report: Mapping[str, Any],
    *,
    feasible: bool,
    cons: Constraints,
    margin: float,
    tested: Mapping[str, Any] | None = None,
    falsified: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The verdict on the best set found (its ``set_report`` with "holdout"): {"recommended",
    "status", "action" ("apply" or "keep_tested"), "min_improvement", "binding", "tested_misses",
    "statement"}. ``tested``: the tested controller's report; ``falsified``: the worst point of
    the falsification search that the set fails ({"constraint", "parameters", "value",
    "limit"}), None if it found none."""
    held = report.get("holdout")
    improvement = report.get("mean_improvement")
    status = _status(report, feasible, held, falsified, improvement, margin)
    bind = binding(report, cons)
    tested_misses = list((tested or {}).get("violations") or [])
    out = {
        "recommended": status == "recommended",
        "status": status,
        "action": "apply" if status == "recommended" else "keep_tested",
        "min_improvement": margin,
        "binding": bind,
        "tested_misses": tested_misses,
    }
    out["statement"] = _statement(status, report, held, falsified, bind, tested, margin)
    return out


def _status(report, feasible, held, falsified, improvement, margin) -> str:
    holdout_fails = bool(held and held["n_pass"] < held["n"])
    # Met on every scenario and failed on holdout points only: the holdout is the reason.
    if (not feasible or not report["constraints_met"]) and (
        report["violations"] or not holdout_fails
    ):
        return "fails_constraints"
    if holdout_fails:
        return "fails_holdout"
    if falsified is not None:
        return "fails_falsification"
    if improvement is None or not improvement > margin:
        return "no_improvement"
    return "recommended"


def _gain_words(improvement: float | None) -> str:
    if improvement is None:
        return "could not be verified"
    if improvement >= 0:
        return f"is {100 * improvement:.0f} % better than the tested controller on average"
    return f"is {-100 * improvement:.0f} % worse than the tested controller on average"


def _statement(status, report, held, falsified, bind, tested, margin) -> str:
    improvement = report.get("mean_improvement")
    keep = " Keep the tested controller."
    if status == "recommended":
        where = f" and all {held['n']} holdout points" if held else ""
        return (
            f"The suggestion meets the constraints on every feasible scenario{where}, and the "
            "falsification search found no operating point that breaks them. Verified mean "
            f"improvement over the feasible scenarios: {100 * improvement:.0f} %."
            + _refined_words(report.get("refinements") or [], improvement)
        )
    if status == "fails_constraints":
        reasons = "; ".join(
            (f"scenario {v['index']}: " if v["index"] is not None else "") + v["reason"]
            for v in report["violations"][:5]
        )
        detail = f" ({reasons})" if reasons else ""  # no violation named: no empty "()"
        return (
            "No parameter set within the reference bounds meets the constraints on every "
            f"scenario{detail}; the best set found {_gain_words(improvement)}."
            + _tested_words(tested)
            + keep
        )
    if status == "fails_holdout":
        refined = report.get("refinements") or []
        tried = (
            " Held to those points as well, no set within the bounds improves on the tested "
            "controller on average: this plant cannot give both here."
            if refined and refined[-1].get("kept") is False
            else ""
        )
        return (
            "The best set found meets the constraints on the scenarios but fails "
            f"{held['n'] - held['n_pass']} of {held['n']} holdout points (listed); it "
            f"{_gain_words(improvement)}." + tried + keep
        )
    if status == "fails_falsification":
        point = ", ".join(f"{k} = {v:.4g}" for k, v in falsified["parameters"].items())
        return (
            "The falsification search found an operating point where the best set found breaks "
            f"its {falsified['constraint'].replace('_', ' ')} limit ({falsified['value']:.3g} "
            f"against {falsified['limit']:g}) at {point}; it {_gain_words(improvement)}." + keep
        )
    limits = ", ".join(_limit_words(b) for b in bind) or "the constraints"
    text = (
        f"With {limits} the best set found {_gain_words(improvement)}, not more than the "
        f"{100 * margin:.0f} % a change needs."
    )
    text += _tested_words(tested)
    if bind:
        text += (
            " The binding limit: "
            + "; ".join(f"{_value_words(b)} at the limit {b['limit']:g}" for b in bind[:3])
            + "."
        )
    return text + keep


def _refined_words(refinements, improvement: float) -> str:
    """What holding the first set's failed points cost, with the first of them ('' none)."""
    first = refinements[0] if refinements else None
    if not first or first.get("mean_improvement") is None or not first.get("points"):
        return ""
    point = first["points"][0]
    where = ", ".join(f"{k} = {v:.4g}" for k, v in point["parameters"].items())
    n = first.get("holdout_failures", 0) + first.get("falsification_failures", 0)
    return (
        f" The first set found (Kp {first['kp']:.4g}, Ti {first['ti']:.4g} s) was "
        f"{100 * first['mean_improvement']:.0f} % better but failed {n} operating point"
        f"{'s' if n != 1 else ''} (e.g. {where}: {point['reason']}); held to them, the "
        f"suggestion keeps {100 * improvement:.0f} %."
    )


def _tested_words(tested: Mapping[str, Any] | None) -> str:
    """Which constraints the tested controller misses itself, as a sentence ('' unknown)."""
    if tested is None:
        return ""
    misses = tested.get("violations") or []
    if not misses:
        return " The tested controller meets them."
    return (
        " The tested controller misses them itself: "
        + "; ".join(
            (f"scenario {v['index']}: " if v.get("index") is not None else "") + v["reason"]
            for v in misses[:3]
        )
        + "."
    )
