"""Acceptance criteria: what a loop must show on every scenario (and on its measured step test)
to be accepted, as ``/acceptance`` of a config states it.

A criterion is a threshold on one figure of a run, in a unit, over a scope of scenarios:

==================== =================================== ================= ===============
``kpi``              the figure                          units             passes when
==================== =================================== ================= ===============
settling_time        time from the step after which y    s, min, h, % (of  value <= threshold
                     stays in the band (``band`` of the  the window)
                     step, at least ``band_abs``)
rise_time            10 -> 90 % of the step              s, min, h, %      value <= threshold
overshoot            beyond the final setpoint           % (of the step),  value <= threshold
                                                         y (unit of y)
steady_state_error   abs mean error over the last 5 %    y, % (of step)    value <= threshold
oscillation          largest half-cycle amplitude in the y                 fewer than ``count``
                     second half (Hagglund's loads)                        half-cycles above it
reversals_per_hour   turns of u by ``deadband`` % or     1/h               value <= threshold
                     more, per hour of the window
saturation_time      time with u at a limit              s, min, h, %      value <= threshold
eta                  KPI_opt / KPI of the run            1                 value >= threshold
==================== =================================== ================= ===============

``scope``: ``all`` (every feasible scenario), ``setpoint_steps`` (scenarios whose setpoint
steps) or ``disturbance_steps`` (a constant setpoint while a disturbance steps). The margin is
threshold - value (value - threshold for eta): positive passes, negative fails by that much.

:func:`expand` resolves ``/acceptance`` of a config after the schema's defaults: the template
(``assessment.acceptance.templates``: the system type's, else generic) gives the criteria when
the config lists none, and every criterion gets its id, unit, scope and detector settings, so
the complete config in results.json says exactly what was judged.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from assessment.acceptance import templates
from assessment.errors import ConfigIssue

TIME_UNITS = {"s": 1.0, "min": 60.0, "h": 3600.0}

#: Each figure's units (the first is the default), and whether it passes at most or at least.
KPI_UNITS: dict[str, tuple[str, ...]] = {
    "settling_time": ("s", "min", "h", "%"),
    "rise_time": ("s", "min", "h", "%"),
    "overshoot": ("%", "y"),
    "steady_state_error": ("y", "%"),
    "oscillation": ("y",),
    "reversals_per_hour": ("1/h",),
    "saturation_time": ("s", "min", "h", "%"),
    "eta": ("1",),
}
AT_LEAST = frozenset({"eta"})
#: Figures that exist only for a setpoint step: their default scope.
STEP_ONLY = frozenset({"settling_time", "rise_time", "overshoot"})
SCOPES = ("all", "setpoint_steps", "disturbance_steps")
#: The settings each figure has beyond id, kpi, threshold, unit, scope and note.
SETTINGS: dict[str, tuple[str, ...]] = {
    "settling_time": ("band", "band_abs"),
    "reversals_per_hour": ("deadband",),
    "oscillation": ("count", "min_half_period"),
}
_COMMON = ("id", "kpi", "threshold", "unit", "scope", "note")

_NAMES = {
    "settling_time": "settling time",
    "rise_time": "rise time",
    "overshoot": "overshoot",
    "steady_state_error": "steady-state error",
    "oscillation": "no sustained oscillation",
    "reversals_per_hour": "actuator reversals",
    "saturation_time": "time at an output limit",
    "eta": "eta",
}
_SCOPE_WORDS = {
    "all": "every feasible scenario",
    "setpoint_steps": "setpoint steps",
    "disturbance_steps": "disturbance steps",
}


@dataclass(frozen=True)
class Criterion:
    """One criterion, complete (see the module docstring). ``band`` is a fraction of the step,
    ``band_abs`` and an oscillation's ``threshold`` in the unit of y, ``deadband`` in % of the
    output range, ``min_half_period`` in s."""

    id: str
    kpi: str
    threshold: float
    unit: str
    scope: str
    note: str = ""
    band: float = 0.05
    band_abs: float = 0.0
    deadband: float = 1.0
    count: int = 4
    min_half_period: float = 10.0

    @classmethod
    def of(cls, data: Mapping[str, Any]) -> Criterion:
        return cls(**{f.name: data[f.name] for f in fields(cls) if f.name in data})

    def to_dict(self) -> dict[str, Any]:
        """The settings that count for its figure (a settling band, a reversal deadband, the
        oscillation detector's count and half-period)."""
        keep = _COMMON + SETTINGS.get(self.kpi, ())
        return {name: getattr(self, name) for name in keep}

    @property
    def at_least(self) -> bool:
        return self.kpi in AT_LEAST

    def margin(self, value: float) -> float:
        """threshold - value (value - threshold for an at-least figure): >= 0 passes."""
        return value - self.threshold if self.at_least else self.threshold - value

    def passes(self, value: float) -> bool:
        """At the threshold passes; a rounding error of 1e-9 of it does not fail."""
        return self.margin(value) >= -1e-9 * max(1.0, abs(self.threshold))

    def label(self, y_unit: str = "") -> str:
        """ "settling time <= 30 min (band 5 % of the step, at least 0.3 K)" and the like."""
        unit = unit_text(self.unit, y_unit)
        name = _NAMES[self.kpi]
        if self.kpi == "oscillation":
            return f"{name} (amplitude {self.threshold:g}{unit}, {self.count} half-cycles)"
        sign = ">=" if self.at_least else "<="
        text = f"{name} {sign} {self.threshold:g}{unit}"
        if self.kpi == "settling_time":
            band = f"band {100 * self.band:g} % of the step"
            if self.band_abs > 0:
                band += f", at least {self.band_abs:g}{unit_text('y', y_unit)}"
            text += f" ({band})"
        return text

    def scope_text(self) -> str:
        return _SCOPE_WORDS[self.scope]


def unit_text(unit: str, y_unit: str = "") -> str:
    """A unit as written after a number: " min", " %" (of the window for times), " K"."""
    if unit == "y":
        return f" {y_unit}" if y_unit else ""
    if unit == "1":
        return ""
    if unit == "1/h":
        return " per hour"
    return f" {unit}"


@dataclass(frozen=True)
class CriteriaSet:
    """A named set of criteria and the template it started from."""

    name: str
    template: str
    criteria: tuple[Criterion, ...]

    @classmethod
    def of(cls, data: Mapping[str, Any]) -> CriteriaSet:
        """From a complete ``/acceptance`` (``expand`` filled it in)."""
        return cls(
            name=str(data.get("name") or ""),
            template=str(data.get("template") or ""),
            criteria=tuple(Criterion.of(c) for c in data.get("criteria") or []),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "template": self.template,
            "criteria": [c.to_dict() for c in self.criteria],
        }


def expand(data: dict) -> list[ConfigIssue]:
    """Fill in ``data["acceptance"]`` (a config with the schema's defaults) in place: the
    template, the name, the criteria with every setting; the problems at their pointers. A
    config without ``acceptance`` has no criteria and is left as it is."""
    acceptance = data.get("acceptance")
    if acceptance is None:
        return []
    system = data.get("system")
    system_type = system.get("type") if isinstance(system, Mapping) else None
    name = acceptance.get("template") or templates.template_for(system_type)
    if name not in templates.TEMPLATES:
        known = ", ".join(templates.template_names())
        return [ConfigIssue("/acceptance/template", f"unknown template '{name}' (known: {known})")]
    chosen = templates.template(name)
    acceptance["template"] = name
    acceptance.setdefault("name", chosen["name"])
    if acceptance.get("criteria") is None:
        acceptance["criteria"] = chosen["criteria"]
    defaults = _defaults(data)
    issues: list[ConfigIssue] = []
    seen: set[str] = set()
    complete = []
    for i, raw in enumerate(acceptance["criteria"]):
        c, found = complete_criterion(raw, defaults, f"/acceptance/criteria/{i}", seen)
        complete.append(c)
        issues += found
    acceptance["criteria"] = complete
    return issues


def _defaults(data: Mapping[str, Any]) -> dict[str, Any]:
    """The settings a criterion takes from the rest of the config when it names none."""
    constraints = (data.get("suggestion") or {}).get("constraints") or {}
    osc = constraints.get("oscillation") or {}
    return {
        "band_abs": 0.0,
        "band": float((data.get("kpi") or {}).get("settling_band", 0.05)),
        "deadband": float(constraints.get("reversal_deadband", 1.0)),
        "count": int(osc.get("count", 4)),
        "min_half_period": float(osc.get("min_half_period", 10.0)),
    }


def complete_criterion(
    raw: Mapping[str, Any], defaults: Mapping[str, Any], pointer: str, seen: set[str]
) -> tuple[dict[str, Any], list[ConfigIssue]]:
    """One criterion with every setting (``seen``: the ids so far, extended), and its
    problems: a unit the figure has not, an id given twice."""
    c = copy.deepcopy(dict(raw))
    kpi = c["kpi"]
    issues = []
    units = KPI_UNITS[kpi]
    c.setdefault("unit", units[0])
    if c["unit"] not in units:
        issues.append(
            ConfigIssue(
                f"{pointer}/unit",
                f"{kpi} is judged in {', '.join(units)}, not in '{c['unit']}'",
            )
        )
    c.setdefault("scope", "setpoint_steps" if kpi in STEP_ONLY else "all")
    c.setdefault("note", "")
    for name in SETTINGS.get(kpi, ()):
        c.setdefault(name, defaults[name])
    if kpi == "oscillation" and not c["threshold"] > 0:
        issues.append(ConfigIssue(f"{pointer}/threshold", "an oscillation's amplitude must be > 0"))
    cid = c.setdefault("id", _free_id(kpi, seen))
    if cid in seen:
        issues.append(ConfigIssue(f"{pointer}/id", f"the id '{cid}' is given to two criteria"))
    seen.add(cid)
    c["threshold"] = float(c["threshold"])
    return Criterion.of(c).to_dict(), issues


def _free_id(kpi: str, seen: set[str]) -> str:
    if kpi not in seen:
        return kpi
    n = 2
    while f"{kpi}_{n}" in seen:
        n += 1
    return f"{kpi}_{n}"
