"""Readable names with units for the columns people read: scenario parameters
("setpoint.initial" -> "setpoint, initial (K)") and KPIs ("steady_state_error" ->
"steady-state error (K)"). The keys stay as they are in CSV and JSON; tables show these.
"""

from __future__ import annotations

from collections.abc import Mapping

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
