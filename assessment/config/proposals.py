"""Starting values of a config from the system's model description, and warnings where a
config's ranges lie far from what the model says is typical.

A model's variables (the ``variables`` of ``fmu.describe_model(...).to_dict()``: dicts with
"name", "causality", "unit", "start", "description") tell the typical value of the controlled
output: its own start value, or else the start value of the variable that shares its unit and
most of its name (T_room -> T_room_nom). A setpoint of 0 -> 1..2 on a room model in K (about
293 K) then becomes 293.15 -> 294.15..296.15.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

#: Units of temperature: a step of a few kelvin is typical, a setpoint tens of kelvin away is far.
TEMPERATURE_UNITS = {"K", "degC", "°C", "C", "degF"}
_WORDS = re.compile(r"[A-Za-z]+|\d+")
_NOMINAL = ("nom", "nominal", "set", "start", "init", "initial", "design")


@dataclass(frozen=True)
class Typical:
    """value: the typical value of a variable; unit (or None); source: the variable it is
    read from (the variable itself or a relative, e.g. ``T_room_nom``)."""

    value: float
    unit: str | None
    source: str

    @property
    def step(self) -> float:
        """A typical setpoint step: 1 K for temperatures, else 5 % of the value (1 at 0)."""
        if self.unit in TEMPERATURE_UNITS:
            return 1.0
        return 0.05 * abs(self.value) if self.value else 1.0

    @property
    def far(self) -> float:
        """A distance from the typical value beyond which a range is suspicious: 30 K for
        temperatures, else half the value (or 10 steps at 0)."""
        if self.unit in TEMPERATURE_UNITS:
            return 30.0
        return 0.5 * abs(self.value) if self.value else 10.0 * self.step


def _start(v: Mapping[str, Any]) -> float | None:
    try:
        value = float(v.get("start"))
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _words(name: str) -> set[str]:
    return {w.lower() for w in _WORDS.findall(name)}


def typical(variables: Iterable[Mapping[str, Any]], name: str) -> Typical | None:
    """The typical value of variable ``name`` (see the module's docstring), or None when the
    model description tells nothing about it."""
    variables = list(variables)
    own = next((v for v in variables if v.get("name") == name), None)
    if own is None:
        return None
    unit = own.get("unit")
    if _start(own) is not None:
        return Typical(_start(own), unit, name)
    words = _words(name)
    best, best_score = None, 0.0
    for v in variables:
        value = _start(v)
        if v is own or value is None or v.get("unit") != unit or unit is None:
            continue
        shared = len(words & _words(v.get("name", "")))
        nominal = any(w in _words(v.get("name", "")) for w in _NOMINAL)
        score = (
            shared + (0.5 if nominal else 0.0) + (0.25 if v.get("causality") == "parameter" else 0)
        )
        if score > best_score:
            best, best_score = v, score
    if best is None:
        return None
    return Typical(_start(best), unit, str(best["name"]))


def setpoint(variables: Iterable[Mapping[str, Any]], y: str) -> dict | None:
    """A step setpoint spec around the typical value of y: from it to 1..3 steps above; None
    when nothing is known."""
    t = typical(variables, y)
    if t is None:
        return None
    return {
        "function": "step",
        "initial": _round(t.value),
        "final": {"min": _round(t.value + t.step), "max": _round(t.value + 3 * t.step)},
    }


def _round(value: float) -> float:
    return float(f"{value:.6g}")


def _values(spec: Any) -> Iterable[tuple[str, float]]:
    """(key, number) of a signal spec's fixed values and range ends."""
    if not isinstance(spec, Mapping):
        return
    for key, value in spec.items():
        if key in ("function", "variable"):
            continue
        if isinstance(value, Mapping):
            for end in ("min", "max"):
                if isinstance(value.get(end), int | float):
                    yield f"{key}/{end}", float(value[end])
        elif isinstance(value, int | float) and not isinstance(value, bool):
            yield key, float(value)


#: Keys of a signal spec that are values of the signal (not times, periods or durations).
_LEVEL_KEYS = {"initial", "final", "value", "offset", "low", "high"}


def far_ranges(
    config: Mapping[str, Any], variables: Sequence[Mapping[str, Any]]
) -> list[tuple[str, str]]:
    """(JSON pointer, sentence) for each setpoint or disturbance level of ``config`` that lies
    far from the typical value of its variable (see :attr:`Typical.far`)."""
    system = config.get("system") if isinstance(config.get("system"), Mapping) else {}
    doe = config.get("doe") or {}
    checks: list[tuple[str, str | None, Any]] = [
        ("/doe/setpoint", system.get("y"), doe.get("setpoint"))
    ]
    for i, d in enumerate(doe.get("disturbances") or []):
        if isinstance(d, Mapping):
            checks.append((f"/doe/disturbances/{i}", d.get("variable"), d))
    out = []
    for base, name, spec in checks:
        t = typical(variables, name) if name else None
        if t is None:
            continue
        for key, value in _values(spec):
            if key.split("/")[0] in _LEVEL_KEYS and abs(value - t.value) > t.far:
                unit = f" {t.unit}" if t.unit else ""
                out.append(
                    (
                        f"{base}/{key}",
                        f"{value:g}{unit} lies far from {name}'s typical value "
                        f"{t.value:g}{unit} (from {t.source} in the model description): check "
                        "the unit and the range",
                    )
                )
    return out
