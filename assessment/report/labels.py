"""Readable names with units and numbers for people, one rule for report.html, the pages and
the facility manager's report: scenario parameters ("setpoint.initial" -> "setpoint, initial
(K)"), KPIs ("steady_state_error" -> "steady-state error (K)"), the gains ("Kp (%/K)"), the
units of a run's loop, and numbers to three significant digits. The keys stay as they are in
CSV and JSON; tables and figures show these.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

#: Keys of a signal spec that are times (s); the others are values of the signal.
TIME_KEYS = {"time", "duration", "period", "width"}
#: Keys with a unit of their own.
OWN_UNITS = {"phase": "rad"}

_KPI_WORDS = {
    "iae": "IAE",
    "itae": "ITAE",
    "ise": "ISE",
    "itse": "ITSE",
    "rise_time": "rise time",
    "settling_time": "settling time",
    "overshoot": "overshoot",
    "steady_state_error": "steady-state error",
    "actuator_travel": "actuator travel",
    "reversals": "reversals",
    "saturation_time": "time saturated",
}


def kpi_unit(name: str, y_unit: str | None = None) -> str:
    """The unit of a KPI for an output in ``y_unit`` (None: 'y'): "K·s²" for ITAE in K."""
    y = y_unit or "y"
    return {
        "iae": f"{y}·s",
        "itae": f"{y}·s²",
        "ise": f"{y}²·s",
        "itse": f"{y}²·s²",
        "rise_time": "s",
        "settling_time": "s",
        "overshoot": "%",
        "steady_state_error": y,
        "actuator_travel": "%",
        "reversals": "",
        "saturation_time": "s",
    }.get(name, "")


def kpi_label(name: str, y_unit: str | None = None) -> str:
    """'settling time (s)', 'ITAE (K·s²)', 'reversals'; an unknown key as it is."""
    words = _KPI_WORDS.get(name, name.replace("_", " "))
    unit = kpi_unit(name, y_unit)
    return f"{words} ({unit})" if unit else words


def parameter_label(
    name: str, *, y_unit: str | None = None, units: Mapping[str, str | None] | None = None
) -> str:
    """A design parameter "<signal>.<key>" for people: the setpoint's in y's unit, a
    disturbance's in its variable's unit (``units``: variable -> unit), times in s.
    "T_air_in.value" -> "T_air_in (K)"; "setpoint.final" -> "setpoint, final (K)"."""
    signal, _, key = name.rpartition(".")
    if not signal:
        return name
    if key in TIME_KEYS:
        unit = "s"
    elif key in OWN_UNITS:
        unit = OWN_UNITS[key]
    elif signal == "setpoint":
        unit = y_unit
    else:
        unit = (units or {}).get(signal)
    head = signal if key == "value" else f"{signal}, {key.replace('_', ' ')}"
    return f"{head} ({unit})" if unit else head


def num(value: Any, digits: int = 3) -> str:
    """A number for people: three significant digits, thousands separated, '—' for none."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "—"
    if not math.isfinite(value):
        return "—"
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    decimals = max(0, digits - 1 - magnitude)
    return f"{value:,.{decimals}f}"


def percent(fraction: Any) -> str:
    """A fraction as whole percent ('—' for none); a value that rounds to 0 is '0 %', never
    '-0 %'."""
    try:
        fraction = float(fraction)
    except (TypeError, ValueError):
        return "—"
    if not math.isfinite(fraction):
        return "—"
    return f"{round(100.0 * fraction)} %"  # round() gives an int: no "-0"


def run_units(
    results: Mapping[str, Any], variable_units: Mapping[str, str | None] | None = None
) -> dict[str, Any]:
    """The units a run's tables and figures name: {"y": unit of y or None, "u", "kp":
    [u]/[y], "variables": FMU variable -> unit}. From the run's ``summary.units`` (what the
    model description said when it ran); ``variable_units`` (variable -> unit, e.g. read from
    the model description again) fills what the summary does not say. A dimensionless y ("1")
    names no unit; results that say nothing of units (no summary, no ``variable_units``) are
    taken in K and %, as ``narrative.loop_units`` takes them."""
    summary = results.get("summary") or {}
    given = summary.get("units") or {}
    if not given and variable_units is None:
        given = {"y": "K", "u": "%", "kp": "%/K"}
    system = (results.get("config") or {}).get("system")
    y_name = system.get("y") if isinstance(system, dict) else None
    variables = {k: v for k, v in (variable_units or {}).items() if v}
    variables.update({k: v for k, v in (given.get("variables") or {}).items() if v})
    y = given.get("y") or variables.get(y_name or "")
    y = None if y == "1" else y
    u = given.get("u") or "%"
    return {
        "y": y,
        "u": u,
        "kp": given.get("kp") or (f"{u}/{y}" if y else u),
        "variables": variables,
    }


def gain_label(name: str, kp_unit: str) -> str:
    """'Kp (%/K)', 'Ti (s)', 'Td (s)' for "kp", "ti", "td"."""
    return f"{name.capitalize()} ({kp_unit if name == 'kp' else 's'})"


def parameter_titles(names: Sequence[str], units: Mapping[str, Any]) -> dict[str, str]:
    """Each scenario parameter's readable name with its unit (``units``: :func:`run_units`)."""
    return {
        n: parameter_label(n, y_unit=units.get("y"), units=units.get("variables")) for n in names
    }
