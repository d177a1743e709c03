"""How large a number that stands for a model variable may be where the model description
declares no range for it.

The rule: a value of a variable (a system parameter, a calibration tuner's bounds and start,
a level of the setpoint's or a disturbance's input function) lies inside the ``min``/``max``
that the model description declares for it (checked where each is read), and on a side where
it declares none, its magnitude is at most ``FACTOR`` (1e9) times the variable's scale: the
absolute value of its declared start, at least 1. So 1e307 is refused for a parameter whose
start is 0.5 (its squares overflow the KPIs and a fit's residuals: a calibration "done" with
K = null), and any physical value of a building's model passes (a heat flow of 5e10 W with a
start of 50 kW, a pressure of 1e7 Pa without a start). The reference PID's bounds (Kp in %/K,
Ti and Td in s) are no model variable: they are held to FACTOR itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from assessment.errors import ConfigIssue
from assessment.fmi.fmu_description import ModelInfo, VariableInfo

#: Magnitude of a value, in units of its variable's scale, past which it is not physical.
FACTOR = 1e9
#: The fields of an input function that are levels of its variable (the others are times).
LEVELS = ("value", "initial", "final", "offset", "amplitude", "low", "high")


def _number(text: str | None) -> float | None:
    try:
        value = float(text) if text is not None else None
    except ValueError:
        return None
    return value if value is not None and math.isfinite(value) else None


def limit(v: VariableInfo | None) -> float:
    """The largest magnitude a value of ``v`` may have on a side without a declared range."""
    start = _number(v.start) if v is not None else None
    return FACTOR * max(1.0, abs(start or 0.0))


def issue(pointer: str, value: Any, v: VariableInfo | None, info: ModelInfo) -> ConfigIssue | None:
    """``value`` beyond the magnitude allowed on a side of ``v`` that declares no min or max
    (a declared side is checked against its bound where the value is read), else None."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    side = "max" if value > 0 else "min"
    if v is not None and _number(getattr(v, side)) is not None:
        return None
    most = limit(v)
    if abs(value) <= most:
        return None
    name = f"'{v.name}'" if v is not None else "the variable"
    return ConfigIssue(
        pointer,
        f"{value:g} is not a physical value of {name}: {Path(info.path).name} declares no "
        f"{side} for it, so its magnitude may be at most {most:g} ({FACTOR:g} times the "
        "larger of 1 and its start's); declare the range in the model description, or give "
        "a value within it",
    )


def config_issues(data: Mapping[str, Any], info: ModelInfo) -> list[ConfigIssue]:
    """The values of an assessment config (filled in) beyond their magnitude: the system's
    parameters, the levels of the setpoint (of y) and of each disturbance (of its variable),
    and the reference PID's bounds."""
    system = data.get("system") or {}
    out = []
    for name, value in (system.get("parameters") or {}).items():
        key = str(name).replace("~", "~0").replace("/", "~1")
        out.append(issue(f"/system/parameters/{key}", value, info.variable(name), info))
    doe = data.get("doe") or {}
    y = info.variable(system.get("y") or "")
    out += _signal_issues("/doe/setpoint", doe.get("setpoint"), y, info)
    for i, d in enumerate(doe.get("disturbances") or []):
        variable = info.variable(d.get("variable") or "") if isinstance(d, dict) else None
        out += _signal_issues(f"/doe/disturbances/{i}", d, variable, info)
    reference = (data.get("simulation") or {}).get("reference") or {}
    for key in ("kp", "ti", "td"):
        for j, value in enumerate(reference.get(key) or []):
            if isinstance(value, int | float) and not isinstance(value, bool):
                if abs(value) > FACTOR:
                    out.append(
                        ConfigIssue(
                            f"/simulation/reference/{key}/{j}",
                            f"{value:g} is not a physical bound of {key}: at most {FACTOR:g}",
                        )
                    )
    return [x for x in out if x is not None]


def _signal_issues(
    pointer: str, spec: Any, v: VariableInfo | None, info: ModelInfo
) -> list[ConfigIssue | None]:
    """The levels of an input function: numbers or {"min", "max"} ranges."""
    if not isinstance(spec, dict):
        return []
    out = []
    for key in LEVELS:
        level = spec.get(key)
        if isinstance(level, dict):
            out += [issue(f"{pointer}/{key}/{m}", level.get(m), v, info) for m in ("min", "max")]
        else:
            out.append(issue(f"{pointer}/{key}", level, v, info))
    return out
