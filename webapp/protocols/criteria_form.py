"""The criteria form: one row per criterion (threshold, unit, scope, a settling band, remove)
and one row to add a criterion, read back into ``/acceptance`` as the config schema states it.

Values are read as typed; one that is not a number stays text, so the schema reports it at
its pointer (``/acceptance/criteria/0/threshold: ... is not of type 'number'``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from assessment.acceptance.criteria import KPI_UNITS, SCOPES

_SCOPE_LABELS = {
    "all": "every feasible scenario",
    "setpoint_steps": "setpoint steps",
    "disturbance_steps": "disturbance steps",
}


def choices() -> dict[str, Any]:
    return {
        "kpis": list(KPI_UNITS),
        "units": KPI_UNITS,
        "scopes": [(s, _SCOPE_LABELS[s]) for s in SCOPES],
    }


def rows(acceptance: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each criterion with its units to choose from and its settling band in % of the step."""
    out = []
    for i, c in enumerate(acceptance.get("criteria") or []):
        band = c.get("band")
        out.append(
            {
                **c,
                "n": i,
                "units": KPI_UNITS.get(c.get("kpi"), ()),
                "band_percent": None if band is None else round(100 * float(band), 6),
                "settling": c.get("kpi") == "settling_time",
            }
        )
    return out


def _number(text: str | None) -> Any:
    """A number as typed ("2,5" read as 2.5), else the text itself for the schema to refuse."""
    if text is None:
        return None
    text = text.strip()
    try:
        return float(text.replace(",", ".")) if text else None
    except ValueError:
        return text


def _edited(post: Mapping[str, str], i: int, old: Mapping[str, Any]) -> dict[str, Any]:
    """Row ``i`` of the form over the criterion it shows."""
    c = dict(old)
    for key in ("threshold", "band_abs"):
        if f"c{i}-{key}" in post:
            c[key] = _number(post.get(f"c{i}-{key}"))
    if f"c{i}-band" in post:
        band = _number(post.get(f"c{i}-band"))
        c["band"] = band / 100.0 if isinstance(band, float) else band
    for key in ("unit", "scope", "note"):
        if post.get(f"c{i}-{key}") is not None:
            c[key] = post[f"c{i}-{key}"]
    return {k: v for k, v in c.items() if v is not None}


def from_post(post: Mapping[str, str], current: Mapping[str, Any]) -> dict[str, Any]:
    """``/acceptance`` from the submitted form; settings the form does not show (a reversal
    deadband, the oscillation detector's count) are kept from ``current``."""
    criteria = [
        _edited(post, i, old)
        for i, old in enumerate(current.get("criteria") or [])
        if not post.get(f"c{i}-remove")
    ]
    kpi = (post.get("new-kpi") or "").strip()
    if kpi:
        added: dict[str, Any] = {"kpi": kpi, "threshold": _number(post.get("new-threshold"))}
        if post.get("new-unit"):
            added["unit"] = post["new-unit"]
        criteria.append({k: v for k, v in added.items() if v is not None})
    out = {"template": current.get("template"), "criteria": criteria}
    name = (post.get("name") or "").strip() or current.get("name")
    if name:
        out["name"] = name
    return out
