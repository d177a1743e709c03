"""Typed reading of the web app's environment variables, for ``webapp.settings`` only.

Each reader returns the default when the variable is unset (or, for numbers and switches,
set to blanks) and raises ImproperlyConfigured naming the variable and its value when the
value is not of the type: a mistyped setting stops the process at start instead of being
taken as something else.
"""

from __future__ import annotations

import math
import os

from django.core.exceptions import ImproperlyConfigured

_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")


def _text(name: str) -> str | None:
    value = os.environ.get(name)
    return None if value is None or not value.strip() else value.strip()


def _bad(name: str, value: str, wanted: str) -> ImproperlyConfigured:
    return ImproperlyConfigured(f"{name}={value!r} is not {wanted}")


def env_str(name: str, default: str = "") -> str:
    """The variable's value without surrounding blanks; ``default`` when it is unset (a
    variable set to "" stays "")."""
    value = os.environ.get(name)
    return default if value is None else value.strip()


def env_list(name: str, default: str = "") -> list[str]:
    """A comma-separated list, blanks and empty items dropped."""
    return [item.strip() for item in env_str(name, default).split(",") if item.strip()]


def env_bool(name: str, default: bool = False) -> bool:
    """1/true/yes/on or 0/false/no/off (any case)."""
    value = _text(name)
    if value is None:
        return default
    if value.lower() in _TRUE:
        return True
    if value.lower() in _FALSE:
        return False
    raise _bad(name, value, "a switch: give 1 or 0 (also true/false, yes/no, on/off)")


def env_int(name: str, default: int, *, minimum: int | None = 0) -> int:
    """A whole number, at least ``minimum`` (None: any)."""
    value = _text(name)
    if value is None:
        return default
    try:
        number = int(value)
    except ValueError:
        raise _bad(name, value, "a whole number") from None
    if minimum is not None and number < minimum:
        raise _bad(name, value, f"a whole number of at least {minimum}")
    return number


def env_float(name: str, default: float, *, positive: bool = True) -> float:
    """A finite number, greater than 0 unless ``positive`` is False."""
    value = _text(name)
    if value is None:
        return default
    try:
        number = float(value)
    except ValueError:
        raise _bad(name, value, "a number") from None
    if not math.isfinite(number) or (positive and number <= 0):
        raise _bad(name, value, "a finite number greater than 0" if positive else "finite")
    return number
