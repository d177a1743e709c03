"""CSV next to JSON on every list endpoint (?format=csv), one rule for all of them.

A body {"columns": [...], "rows": [[...], ...]} is written as it is; a list of objects (or a
page of them, {"results": [...]}) becomes one row per object, nested objects flattened into
dotted columns ("parameters.setpoint.final"), lists as JSON text. A single object is one row.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

from rest_framework.renderers import BaseRenderer

from webapp.assessments.results import to_csv


def flatten(item: Mapping, prefix: str = "") -> dict:
    """An object as {dotted column: value}, lists and other non-scalars as JSON text."""
    out: dict = {}
    for key, value in item.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        elif isinstance(value, list | tuple):
            out[name] = json.dumps(value)
        else:
            out[name] = value
    return out


def table_of(data) -> tuple[list[str], list[list]]:
    """(columns, rows) of a response body (see the module's docstring)."""
    if isinstance(data, Mapping) and "columns" in data and "rows" in data:
        return list(data["columns"]), [list(r) for r in data["rows"]]
    if isinstance(data, Mapping) and isinstance(data.get("results"), list):
        data = data["results"]
    items = [data] if isinstance(data, Mapping) else list(data or [])
    flat = [flatten(i) if isinstance(i, Mapping) else {"value": i} for i in items]
    columns: list[str] = []
    for row in flat:
        columns += [c for c in row if c not in columns]
    return columns, [[row.get(c) for c in columns] for row in flat]


class CsvRenderer(BaseRenderer):
    media_type = "text/csv"
    format = "csv"
    charset = "utf-8"

    def render(self, data, accepted_media_type=None, renderer_context=None):
        if data is None:
            return b""
        columns, rows = table_of(data)
        return to_csv(columns, rows).encode()
