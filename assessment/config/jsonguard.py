"""Limits on a config before and after JSON parsing: its size, its depth, finite numbers only.

JSON text is checked for size (``$LOOPCHECK_CONFIG_MAX_KB``, default 2048 kB) and nesting
depth (``MAX_DEPTH`` levels of objects and arrays) before it is parsed, so a hostile document
never reaches the recursive parser; NaN, Infinity and numbers too large for a float (1e400)
are refused with the JSON pointer of the field that holds them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import Any

from assessment import environment
from assessment.errors import ConfigError, ConfigIssue

MAX_DEPTH = 32


def max_bytes() -> int:
    return environment.config_max_bytes()


class _NonFinite(str):
    """What the parser leaves for NaN, Infinity or an overflowing number: its own text."""


def _number(text: str) -> float | _NonFinite:
    value = float(text)
    return value if math.isfinite(value) else _NonFinite(text)


def _depth(text: str) -> int:
    """The deepest nesting of objects and arrays in JSON ``text`` (strings skipped)."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def parse(text: str | bytes) -> Any:
    """JSON text -> Python, after the size and depth checks; non-finite numbers stay as
    markers for :func:`nonfinite_issues`. Raises ConfigError (pointer "") for a document too
    large, too deep or not JSON."""
    limit = max_bytes()
    if len(text) > limit:
        raise ConfigError([ConfigIssue("", f"the config is larger than {limit // 1024} kB")])
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError([ConfigIssue("", "the config is not UTF-8 text")]) from None
    if _depth(text) > MAX_DEPTH:
        raise ConfigError(
            [ConfigIssue("", f"the config nests objects and arrays deeper than {MAX_DEPTH} levels")]
        )
    try:
        return json.loads(text, parse_constant=_NonFinite, parse_float=_number)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            [ConfigIssue("", f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}")]
        ) from None


def _walk(data: Any, pointer: str = "") -> Iterator[tuple[str, Any, int]]:
    """(pointer, value, depth) of every node, without recursion."""
    stack = [(pointer, data, 0)]
    while stack:
        here, node, depth = stack.pop()
        yield here, node, depth
        if depth > MAX_DEPTH:
            continue
        if isinstance(node, dict):
            for key, value in node.items():
                name = str(key).replace("~", "~0").replace("/", "~1")
                stack.append((f"{here}/{name}", value, depth + 1))
        elif isinstance(node, list | tuple):
            for i, value in enumerate(node):
                stack.append((f"{here}/{i}", value, depth + 1))


def nonfinite_issues(data: Any) -> list[ConfigIssue]:
    """A 'must be a finite number' issue for every NaN, infinity or overflowing number, and
    one for nesting deeper than MAX_DEPTH."""
    issues = []
    for pointer, value, depth in _walk(data):
        if depth > MAX_DEPTH:
            return [ConfigIssue("", f"the config nests deeper than {MAX_DEPTH} levels")]
        if isinstance(value, _NonFinite) or (isinstance(value, float) and not math.isfinite(value)):
            shown = value if isinstance(value, _NonFinite) else repr(value)
            issues.append(ConfigIssue(pointer, f"must be a finite number, not {shown}"))
    return sorted(issues, key=lambda i: i.pointer)
