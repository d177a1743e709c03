"""Acceptance criteria templates: one per bundled system type, and a generic one.

A template is a named list of criteria (the shape of ``/acceptance/criteria`` in the config
schema) whose thresholds an engineer starts from and edits. Each criterion carries a ``note``
that says why its threshold is what it is; README.md repeats the table.

The reasons, shared by the types:

- Settling: into a band of 5 % of the step (the KPIs' settling band, ``kpi.settling_band``),
  never narrower than 0.3 K: a class B Pt1000 sensor is within +-(0.3 + 0.005 |t|) K, so a
  narrower band cannot be verified on the plant's own step test. The time is the window after
  the step that the paper's set-up assesses (30 min for the reheater's loops): a loop that is
  not in the band by then "misses the setpoint after 30 minutes".
- Overshoot: 10 % of the step, the limit the suggestion is held to
  (``suggestion.constraints.max_overshoot``), so a suggested set is judged by the rule it was
  chosen under.
- Steady-state error: 0.5 K over the last 5 % of the window, the accuracy usually asked of an
  AHU's supply air and of a heating circuit's forward temperature; a room 0.5 K as well, the
  width of a comfort class.
- No sustained oscillation: amplitude 0.2 K, 4 loads in the second half of the window (the
  suggestion's oscillation constraint).
- Actuator reversals: 20 per hour for pumps and mixing valves, 6 for a radiator valve (the
  suggestion's ``max_reversals_per_hour`` of each type): more wears the drive.
- Time at an output limit: 25 % of the window, the league's limit for normal operation; a
  room's night-setback recovery opens its valve fully for long, so 50 % there.
"""

from __future__ import annotations

import copy
from typing import Any


def _settling(threshold: float, unit: str, *, window: str) -> dict[str, Any]:
    return {
        "id": "settling",
        "kpi": "settling_time",
        "threshold": threshold,
        "unit": unit,
        "scope": "setpoint_steps",
        "band": 0.05,
        "band_abs": 0.3,
        "note": f"in the band (5 % of the step, at least 0.3 K: a sensor's tolerance) within "
        f"{window} of the step, the window the paper's set-up assesses",
    }


_OVERSHOOT = {
    "id": "overshoot",
    "kpi": "overshoot",
    "threshold": 10.0,
    "unit": "%",
    "scope": "setpoint_steps",
    "note": "the overshoot limit the suggestion is chosen under",
}
_OSCILLATION = {
    "id": "oscillation",
    "kpi": "oscillation",
    "threshold": 0.2,
    "unit": "y",
    "scope": "all",
    "count": 4,
    "note": "no sustained oscillation above 0.2 K, as the suggestion's constraint",
}


def _steady(threshold: float, why: str) -> dict[str, Any]:
    return {
        "id": "steady_state",
        "kpi": "steady_state_error",
        "threshold": threshold,
        "unit": "y",
        "scope": "all",
        "note": why,
    }


def _reversals(threshold: float, what: str) -> dict[str, Any]:
    return {
        "id": "reversals",
        "kpi": "reversals_per_hour",
        "threshold": threshold,
        "unit": "1/h",
        "scope": "all",
        "deadband": 1.0,
        "note": f"more turns per hour wear {what}",
    }


def _saturation(threshold: float, why: str) -> dict[str, Any]:
    return {
        "id": "saturation",
        "kpi": "saturation_time",
        "threshold": threshold,
        "unit": "%",
        "scope": "all",
        "note": why,
    }


_LEAGUE = "the league's limit of time at an output limit"

TEMPLATES: dict[str, dict[str, Any]] = {
    "reheater-pump-loop": {
        "name": "AHU reheater pump loop: supply air temperature",
        "criteria": [
            _settling(30.0, "min", window="30 min"),
            _OVERSHOOT,
            _steady(0.5, "the supply air held within 0.5 K"),
            _OSCILLATION,
            _reversals(20.0, "the pump's drive"),
            _saturation(25.0, _LEAGUE),
        ],
    },
    "reheater-valve-loop": {
        "name": "AHU reheater valve loop: forward water temperature",
        "criteria": [
            _settling(30.0, "min", window="30 min"),
            _OVERSHOOT,
            _steady(0.5, "the forward temperature held within 0.5 K"),
            _OSCILLATION,
            _reversals(20.0, "the valve's actuator"),
            _saturation(25.0, _LEAGUE),
        ],
    },
    "room-radiator": {
        "name": "Room on a radiator valve: room temperature",
        "criteria": [
            _settling(3.0, "h", window="3 h"),
            _OVERSHOOT,
            _steady(0.5, "the room within half a kelvin, the width of a comfort class"),
            _OSCILLATION,
            _reversals(6.0, "a radiator valve's thermal or motor actuator"),
            _saturation(50.0, "a setback recovery opens the valve fully for long"),
        ],
    },
    "fopdt": {
        "name": "First-order plus dead time loop",
        "criteria": [
            _settling(10.0, "min", window="10 min"),
            _OVERSHOOT,
            _steady(0.5, "the output held within 0.5 of its unit"),
            _OSCILLATION,
            _reversals(20.0, "the actuator"),
            _saturation(25.0, _LEAGUE),
        ],
    },
    "generic": {
        "name": "Generic loop",
        "criteria": [
            {
                **_settling(100.0, "%", window="the window"),
                "band_abs": 0.0,
                "note": "in the band of 5 % of the step by the end of the window",
            },
            _OVERSHOOT,
            {**_steady(2.0, "within 2 % of the step at the end"), "unit": "%"},
            _OSCILLATION,
            _reversals(20.0, "the actuator"),
            _saturation(25.0, _LEAGUE),
        ],
    },
}


def template_names() -> list[str]:
    return list(TEMPLATES)


def template(name: str) -> dict[str, Any]:
    """A template as ``{"name", "criteria"}`` (a fresh deep copy). KeyError if unknown."""
    return copy.deepcopy(TEMPLATES[name])


def template_for(system_type: str | None) -> str:
    """The template of a bundled system type, else the generic one."""
    return system_type if system_type in TEMPLATES else "generic"
