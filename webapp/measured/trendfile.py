"""Uploaded trend logs: checked by reading them with the engine (``assessment.measured.trends``) before
they are stored, what the reading found, and their columns mapped to an FMU's variables.

A trend is read against the site's system model it belongs to: each mapped point's values are
converted from the unit in the file to the unit the model description gives its variable, so
a mapping whose units do not convert is refused with the point named. A point without an FMU
variable (a setpoint) may still be given its unit in the mapping (``{"variable": "", "unit":
"degC"}``). Messages name the uploaded file by its own name, never a temporary copy.

A temperature whose column names no unit is in the trend's ``temperature_unit`` (an option of
the upload, proposed from the site's default; None: in its FMU variable's unit): a point mapped
to a temperature variable without a unit is stored with it (``set_mapping``), and a setpoint
without one beside a process variable in a temperature is read in it (``webapp.measured.steps``).
"""

from __future__ import annotations

from pathlib import Path

from django.conf import settings

from assessment.measured.trends import (
    MAX_BYTES,
    Series,
    Trend,
    TrendError,
    change_of_value_candidates,
    iso,
    read_trend,
    resample,
)
from assessment.measured.units import UnitError, canonical, converter, dimension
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
    "separator": None,
    "decimal": None,
    "order": "refuse",
    "duplicates": "refuse",
    "temperature_unit": None,
}
#: The choices of the reading options (None: detected over the whole file).
SEPARATORS = {";": "semicolon", "\t": "tab", ",": "comma"}
DECIMALS = {",": "comma", ".": "point"}
ORDERS = {"refuse": "refuse rows that run back in time", "sort": "sort the rows by time"}
DUPLICATES = {"refuse": "refuse repeated time stamps", "mean": "average the values at one stamp"}
#: The units a temperature without one may be read in.
TEMPERATURE_UNITS = ("degC", "K", "degF")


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
    for key, choices in (("separator", SEPARATORS), ("decimal", DECIMALS)):
        out[key] = out[key] or None
        if out[key] is not None and out[key] not in choices:
            raise ValueError(f"{key} must be one of {', '.join(map(repr, choices))} or empty")
    for key, choices in (("order", ORDERS), ("duplicates", DUPLICATES)):
        out[key] = out[key] or DEFAULT_OPTIONS[key]
        if out[key] not in choices:
            raise ValueError(f"{key} must be one of {', '.join(choices)}")
    out["temperature_unit"] = temperature_unit(out["temperature_unit"])
    cov = out["change_of_value"] or []
    if isinstance(cov, str):
        cov = [p.strip() for p in cov.split(",") if p.strip()]
    out["change_of_value"] = list(cov)
    return out


def temperature_unit(raw) -> str | None:
    """``raw`` as one of ``TEMPERATURE_UNITS`` (°C, K and °F as the units' table names them),
    None for none; ValueError naming the option."""
    try:
        unit = canonical(raw or None)
    except UnitError:
        unit = "?"
    if unit is not None and unit not in TEMPERATURE_UNITS:
        raise ValueError(f"temperature_unit: '{raw}' is not one of {', '.join(TEMPERATURE_UNITS)}")
    return unit


def local_file(trend: TrendRow) -> Path:
    """Where this host reads a stored trend (fetched from the database at first use)."""
    path = blobs.local_path(trend.sha256, suffix=".csv")
    if path is None:
        raise TrendError(f"the stored trend {trend.sha256[:12]} is missing", code="trend_missing")
    return path


def read(
    path: Path,
    options: dict,
    *,
    name: str | None = None,
    units: dict | None = None,
    target: dict | None = None,
) -> tuple[Trend, Series]:
    """The trend at ``path`` read and resampled with ``options`` (TrendError if it cannot be);
    name: how messages name the file (the uploaded file's own name)."""
    trend = read_trend(
        path,
        name=name,
        time_column=options["time_column"],
        timezone=options["timezone"],
        separator=options["separator"],
        decimal=options["decimal"],
        order=options["order"],
        duplicates=options["duplicates"],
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
    """What reading the file found: layout, separator, decimal mark, time column and format,
    the points with their units, rows, span, gaps, the notes (daylight saving time, sorted or
    averaged rows, thousands grouping) and the points that look logged on change of value."""
    trend, series = read(path, options, name=name)
    found = trend.found
    proposed = change_of_value_candidates(
        trend, max_gap=options["max_gap"], declared=options["change_of_value"]
    )
    zone = trend.timezone
    time_format = found["time_format"]
    if time_format == "local time" and zone:
        time_format = f"local time in {zone}"
    long = found["layout"] == "long"
    return {
        "file": name,
        "layout": "long (point, time, value)" if long else "wide (one column per point)",
        "separator": SEPARATORS.get(found["separator"], found["separator"]),
        "decimal": DECIMALS[found["decimal"]],
        "encoding": found["encoding"],
        "time_column": found["time_column"],
        "time_format": time_format,
        "timezone": zone,
        "points": [{"name": p, "unit": trend.units.get(p)} for p in trend.points],
        "rows": int(trend.row_times.size),
        "start": iso(float(trend.row_times[0])),
        "stop": iso(float(trend.row_times[-1])),
        "samples": int(series.t.size),
        "gaps": [{"from": iso(a), "to": iso(b)} for a, b in series.gaps],
        "notes": list(trend.notes),
        "change_of_value_proposed": [{"point": p, "silences": n} for p, n in proposed.items()],
    }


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


def set_options(trend: TrendRow, changes: dict) -> None:
    """Read the stored trend again with ``changes`` to its options (e.g. the points logged on
    change of value) and store them with what the reading found; TrendError or ValueError
    (naming the option) if it cannot be read so, and nothing is stored."""
    options = options_of({**trend.options, **changes})
    detected = detect(local_file(trend), options, name=trend.original_filename or trend.name)
    trend.options, trend.detected = options, detected
    trend.save(update_fields=["options", "detected"])


def _file_units(trend: TrendRow) -> dict[str, str | None]:
    return {p["name"]: p.get("unit") for p in trend.detected.get("points", [])}


def user_unit(trend: TrendRow, point: str) -> str | None:
    """The unit a point is shown in: the one the mapping gives it, else the file's."""
    entry = trend.mapping.get(point) or {}
    try:
        return canonical(entry.get("unit") or _file_units(trend).get(point))
    except UnitError:
        return None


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
        elif variable in ("", None) and isinstance(entry, dict) and entry.get("unit"):
            try:  # a point without a variable, given its unit
                canonical(entry["unit"])
            except UnitError as exc:
                issues[point] = f"{point}: {exc.message}"
        elif not isinstance(variable, str) or variable not in known:
            issues[point] = f"'{variable}' is not a variable of {trend.system_model.name}"
        else:
            target = known[variable].get("unit")
            try:
                converter(entry.get("unit") or None, target)
            except UnitError as exc:
                issues[point] = f"{point}: {exc.message}"
    return issues


def with_default_units(trend: TrendRow, mapping: dict) -> dict:
    """``mapping`` with the trend's temperature unit given to each entry whose variable is a
    temperature and whose point has no unit in the file nor in the entry."""
    default = (trend.options or {}).get("temperature_unit")
    if not default:
        return mapping
    known, in_file = variables(trend.system_model), _file_units(trend)
    out = {}
    for point, entry in mapping.items():
        if isinstance(entry, dict) and not entry.get("unit") and not in_file.get(point):
            target = known.get(entry.get("variable") or "", {}).get("unit")
            if _is_temperature(target):
                entry = {**entry, "unit": default}
        out[point] = entry
    return out


def _is_temperature(unit) -> bool:
    try:
        return dimension(unit) == "temperature"
    except UnitError:
        return False


def default_unit(trend: TrendRow, point: str, beside: str | None) -> str | None:
    """The unit a point without one is read in beside a point in unit ``beside`` (a setpoint
    beside its process variable): the trend's temperature unit when ``beside`` is a
    temperature and the point has no unit in the file nor in the mapping; else None."""
    default = (trend.options or {}).get("temperature_unit")
    if not default or not _is_temperature(beside):
        return None
    if _file_units(trend).get(point) or (trend.mapping.get(point) or {}).get("unit"):
        return None
    return default


def mapped_series(trend: TrendRow) -> Series:
    """The trend resampled, every mapped point in the unit of its FMU variable."""
    known = variables(trend.system_model)
    units = {p: m["unit"] for p, m in trend.mapping.items() if m.get("unit")}
    target = {
        p: known.get(m["variable"], {}).get("unit")
        for p, m in trend.mapping.items()
        if m.get("variable")
    }
    options = options_of(trend.options)
    name = trend.original_filename or trend.name
    return read(local_file(trend), options, name=name, units=units, target=target)[1]


def set_mapping(trend: TrendRow, mapping: dict) -> dict[str, str]:
    """Store ``mapping`` on ``trend`` (a temperature without a unit given the trend's
    temperature unit) if every entry converts and the trend reads with it; else nothing is
    stored and the issues are returned (point -> message)."""
    mapping = with_default_units(trend, mapping)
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
