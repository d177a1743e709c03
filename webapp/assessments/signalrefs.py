"""The input functions of a config and the uploaded series they name by id: how both the
checks of a web config (``sources``) and this host's copies of its files (``blobs``) find
them, whatever else is wrong with the config."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any


def signal_specs(config: Any) -> Iterator[tuple[str, dict]]:
    """(pointer, spec) of each input function of a config, whatever else is wrong with it."""
    doe = config.get("doe") if isinstance(config, dict) else None
    if not isinstance(doe, dict):
        return
    if isinstance(doe.get("setpoint"), dict):
        yield "/doe/setpoint", doe["setpoint"]
    disturbances = doe.get("disturbances")
    if isinstance(disturbances, list):
        for i, spec in enumerate(disturbances):
            if isinstance(spec, dict):
                yield f"/doe/disturbances/{i}", spec


def series_id(spec: dict) -> int | None:
    """The id of the uploaded series a csv input function names (None: it names none)."""
    value = spec.get("series")
    return value if type(value) is int else None  # not True/False; the schema says the rest
