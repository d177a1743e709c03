"""Uploaded trend logs: checked by reading them with the engine (``assessment.trends``) before
they are stored, what the reading found, and their columns mapped to an FMU's variables.

A trend is read against the site's system model it belongs to: each mapped point's values are
converted from the unit in the file to the unit the model description gives its variable, so
a mapping whose units do not convert is refused with the point named.
"""

from __future__ import annotations

import csv
import re
from datetime import datetime
from pathlib import Path

from django.conf import settings

from assessment.trends import MAX_BYTES, Series, Trend, TrendError, iso, read_trend, resample
from assessment.units import UnitError, converter
from webapp.assessments import blobs
from webapp.assessments.uploads import UploadError, received
from webapp.measured.models import Trend as TrendRow

#: How the options of a trend default.
DEFAULT_OPTIONS = {
    "timezone": None,
    "time_column": None,
    "step": 60.0,
    "max_gap": 900.0,
    "change_of_value": [],
}
_TIME_NAMES = ("time", "timestamp", "date", "datetime", "zeit", "zeitstempel", "datum")
_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d+$")
_SEPARATORS = {";": "semicolon", "\t": "tab", ",": "comma"}


def positive(values: dict, key: str) -> float:
    """``values[key]`` as a number > 0; ValueError naming the key."""
    try:
        value = float(values[key])
    except (TypeError, ValueError):
        raise ValueError(f"{key} must be a number") from None
    if not value > 0:
        raise ValueError(f"{key} must be > 0")
    return value


def options_of(raw: dict) -> dict:
    """The reading options with their defaults; ValueError naming the bad one."""
    out = {**DEFAULT_OPTIONS, **{k: v for k, v in raw.items() if k in DEFAULT_OPTIONS}}
    for key in ("step", "max_gap"):
        out[key] = positive(out, key)
    out["timezone"] = out["timezone"] or None
    out["time_column"] = out["time_column"] or None
    cov = out["change_of_value"] or []
    if isinstance(cov, str):
        cov = [p.strip() for p in cov.split(",") if p.strip()]
    out["change_of_value"] = list(cov)
    return out


def local_file(trend: TrendRow) -> Path:
    """Where this host reads a stored trend (fetched from the database at first use)."""
    path = blobs.local_path(trend.sha256, suffix=".csv")
    if path is None:
        raise TrendError(f"the stored trend {trend.sha256[:12]} is missing", code="trend_missing")
    return path


def read(
    path: Path, options: dict, *, units: dict | None = None, target: dict | None = None
) -> tuple[Trend, Series]:
    """The trend at ``path`` read and resampled with ``options`` (TrendError if it cannot be)."""
    trend = read_trend(
        path,
        time_column=options["time_column"],
        timezone=options["timezone"],
        units=units,
        target_units=target,
    )
    missing = [p for p in options["change_of_value"] if p not in trend.points]
    if missing:
        raise TrendError(
            f"change of value: no point '{missing[0]}' in the trend",
            code="trend_unknown_column",
            column=missing[0],
        )
    series = resample(
        trend,
        step=options["step"],
        max_gap=options["max_gap"],
        change_of_value=options["change_of_value"],
    )
    return trend, series


def detect(path: Path, options: dict, *, name: str) -> dict:
    """What reading the file found: layout, separators, time column and format, the points
    with their units, rows, span, gaps and the notes on daylight saving time."""
    trend, series = read(path, options)
    lines = path.read_text(encoding="utf-8-sig", errors="replace").splitlines()
    header = lines[0]
    sep = max(_SEPARATORS, key=header.count) if any(s in header for s in _SEPARATORS) else ","
    rows = list(csv.reader(lines[:201], delimiter=sep))
    names = [re.sub(r"\s*[\[(].*$", "", c.strip()) for c in rows[0]]
    lower = [n.lower() for n in names]
    column = options["time_column"] or next((n for n in names if n.lower() in _TIME_NAMES), None)
    index = names.index(column) if column in names else 0
    long = "value" in lower and any(p in lower for p in ("point", "name", "datapoint"))
    cells = [c for r in rows[1:] for i, c in enumerate(r) if i != index]
    decimal = "," if sep != "," and any(_DECIMAL_COMMA.match(c.strip()) for c in cells) else "."
    first = rows[1][index] if len(rows) > 1 and index < len(rows[1]) else ""
    return {
        "file": name,
        "layout": "long (point, time, value)" if long else "wide (one column per point)",
        "separator": _SEPARATORS.get(sep, sep),
        "decimal": "comma" if decimal == "," else "point",
        "time_column": names[index],
        "time_format": _time_format(first, options["timezone"]),
        "timezone": trend.timezone,
        "points": [{"name": p, "unit": trend.units.get(p)} for p in trend.points],
        "rows": int(trend.row_times.size),
        "start": iso(float(trend.row_times[0])),
        "stop": iso(float(trend.row_times[-1])),
        "samples": int(series.t.size),
        "gaps": [{"from": iso(a), "to": iso(b)} for a, b in series.gaps],
        "notes": list(trend.notes),
    }


def _time_format(cell: str, zone: str | None) -> str:
    text = cell.strip()
    try:
        float(text)
        return "epoch seconds"
    except ValueError:
        pass
    try:
        if datetime.fromisoformat(text).tzinfo is not None:
            return "ISO 8601 with an offset"
    except ValueError:
        pass
    return f"local time in {zone}" if zone else "local time"


def store_trend(site, system_model, name: str, uploaded, user, *, options: dict) -> TrendRow:
    """Read an uploaded trend CSV (UploadError with the reader's one message if it cannot be
    read) and store it as a Trend of ``site`` against ``system_model``."""
    with received(
        uploaded,
        max_bytes=min(settings.MAX_SERIES_BYTES, MAX_BYTES),
        folder=settings.MEDIA_ROOT,
        suffix=".csv",
        default_name="trend.csv",
    ) as got:
        try:
            detected = detect(got.path, options, name=got.filename)
        except TrendError as exc:
            raise UploadError(exc.message, code=exc.code) from None
        blobs.store(got.sha256, got.path)  # the bytes in the database: every host reads them
        return TrendRow.objects.create(
            site=site,
            system_model=system_model,
            name=name or got.filename,
            original_filename=got.filename,
            sha256=got.sha256,
            size_bytes=got.size_bytes,
            uploaded_by=user,
            options=options,
            detected=detected,
            mapping={},
        )


def variables(system_model) -> dict[str, dict]:
    """name -> variable (name, causality, unit, start, ...) of the model description."""
    return {v["name"]: v for v in system_model.model_info.get("variables", [])}


def mapping_issues(trend: TrendRow, mapping: dict) -> dict[str, str]:
    """point -> what is wrong with its entry of ``mapping`` (point -> {"variable", "unit"}):
    an unknown point or variable, or a unit that does not convert to the variable's."""
    known = variables(trend.system_model)
    points = set(trend.points())
    issues = {}
    for point, entry in mapping.items():
        variable = entry.get("variable") if isinstance(entry, dict) else None
        if point not in points:
            issues[point] = f"'{point}' is not a point of the trend"
        elif not isinstance(variable, str) or variable not in known:
            issues[point] = f"'{variable}' is not a variable of {trend.system_model.name}"
        else:
            target = known[variable].get("unit")
            try:
                converter(entry.get("unit") or None, target)
            except UnitError as exc:
                issues[point] = f"{point}: {exc.message}"
    return issues


def mapped_series(trend: TrendRow) -> Series:
    """The trend resampled, every mapped point in the unit of its FMU variable."""
    known = variables(trend.system_model)
    units = {p: m["unit"] for p, m in trend.mapping.items() if m.get("unit")}
    target = {p: known.get(m["variable"], {}).get("unit") for p, m in trend.mapping.items()}
    options = options_of(trend.options)
    return read(local_file(trend), options, units=units, target=target)[1]


def set_mapping(trend: TrendRow, mapping: dict) -> dict[str, str]:
    """Store ``mapping`` on ``trend`` if every entry converts and the trend reads with it;
    else nothing is stored and the issues are returned (point -> message)."""
    issues = mapping_issues(trend, mapping)
    if issues:
        return issues
    previous, trend.mapping = trend.mapping, mapping
    try:
        mapped_series(trend)
    except TrendError as exc:
        trend.mapping = previous
        return {"": exc.message}
    trend.save(update_fields=["mapping"])
    return {}
