"""Units of measured data and their conversion to an FMU's units.

A unit is a name from the table below (with a few spellings each). Two units convert when they
have the same dimension; a value x in unit a is ``x * scale_a + offset_a`` in the dimension's
base unit (K, 1, m3/s, W, Pa, s, kg/s, m). Temperatures are affine (degC, degF); the rest are
scales. ``None`` or an empty unit means "as the FMU has it" and converts to anything unchanged.
"""

from __future__ import annotations

import re
from collections.abc import Callable

import numpy as np

from assessment.errors import LoopcheckError


class UnitError(LoopcheckError):
    """A unit that is not in the table, or two units that do not convert into each other."""

    code = "unit_invalid"


# name -> (dimension, scale, offset): base = x * scale + offset
_UNITS: dict[str, tuple[str, float, float]] = {
    "K": ("temperature", 1.0, 0.0),
    "degC": ("temperature", 1.0, 273.15),
    "degF": ("temperature", 5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0),
    "1": ("ratio", 1.0, 0.0),
    "%": ("ratio", 0.01, 0.0),
    "m3/s": ("volume_flow", 1.0, 0.0),
    "m3/h": ("volume_flow", 1.0 / 3600.0, 0.0),
    "l/s": ("volume_flow", 1e-3, 0.0),
    "l/min": ("volume_flow", 1e-3 / 60.0, 0.0),
    "l/h": ("volume_flow", 1e-3 / 3600.0, 0.0),
    "kg/s": ("mass_flow", 1.0, 0.0),
    "kg/h": ("mass_flow", 1.0 / 3600.0, 0.0),
    "W": ("power", 1.0, 0.0),
    "kW": ("power", 1e3, 0.0),
    "MW": ("power", 1e6, 0.0),
    "Pa": ("pressure", 1.0, 0.0),
    "hPa": ("pressure", 100.0, 0.0),
    "kPa": ("pressure", 1e3, 0.0),
    "mbar": ("pressure", 100.0, 0.0),
    "bar": ("pressure", 1e5, 0.0),
    "s": ("time", 1.0, 0.0),
    "min": ("time", 60.0, 0.0),
    "h": ("time", 3600.0, 0.0),
    "m": ("length", 1.0, 0.0),
    "mm": ("length", 1e-3, 0.0),
}

_ALIASES = {
    "°C": "degC",
    "degc": "degC",
    "deg c": "degC",
    "celsius": "degC",
    "°F": "degF",
    "degf": "degF",
    "kelvin": "K",
    "k": "K",
    "-": "1",
    "percent": "%",
    "m³/h": "m3/h",
    "m³/s": "m3/s",
    "m^3/h": "m3/h",
    "m^3/s": "m3/s",
    "l/s": "l/s",
    "L/s": "l/s",
    "L/min": "l/min",
    "L/h": "l/h",
    "w": "W",
    "kw": "kW",
}


_PRINTABLE = re.compile(r"[\w%°/^.*() -]{1,16}")


def canonical(unit: str | None) -> str | None:
    """The table's name of ``unit`` (None for no unit). Raises UnitError if unknown."""
    if unit is None or not str(unit).strip():
        return None
    text = str(unit).strip()
    name = text if text in _UNITS else _ALIASES.get(text, _ALIASES.get(text.lower()))
    if name is None:
        known = ", ".join(_UNITS)
        # The text may come from a file's header: shown only when it looks like a unit.
        shown = f"'{text}'" if _PRINTABLE.fullmatch(text) else "(not shown)"
        raise UnitError(f"unit {shown} is not known; known units: {known}")
    return name


def known_units() -> list[str]:
    """Every unit name of the table."""
    return list(_UNITS)


def converter(source: str | None, target: str | None) -> Callable[[np.ndarray], np.ndarray]:
    """A function that converts values from unit ``source`` to unit ``target``.

    Either unit None: no conversion. Raises UnitError for an unknown unit or two units of
    different dimensions (e.g. K and m3/h).
    """
    a, b = canonical(source), canonical(target)
    if a is None or b is None or a == b:
        return lambda x: np.asarray(x, dtype=float)
    dim_a, scale_a, offset_a = _UNITS[a]
    dim_b, scale_b, offset_b = _UNITS[b]
    if dim_a != dim_b:
        raise UnitError(
            f"unit '{source}' ({dim_a.replace('_', ' ')}) does not convert to '{target}' "
            f"({dim_b.replace('_', ' ')})",
            code="unit_mismatch",
        )
    scale = scale_a / scale_b
    offset = (offset_a - offset_b) / scale_b

    def convert(x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float) * scale + offset

    return convert


def dimension(unit: str | None) -> str | None:
    """The dimension of a unit ('temperature', 'ratio', ...); None for no unit."""
    name = canonical(unit)
    return None if name is None else _UNITS[name][0]


def difference_unit(unit: str | None) -> str | None:
    """The unit of a difference of two values in ``unit``: K for degC (a step of 20 -> 25 degC
    is 5 K), the unit itself otherwise (degF differences stay in degF)."""
    name = canonical(unit)
    return "K" if name == "degC" else name


def convert(values, source: str | None, target: str | None) -> np.ndarray:
    """``values`` (array-like) in unit ``source`` expressed in unit ``target``."""
    return converter(source, target)(values)
