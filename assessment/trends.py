"""Trend logs of a building management system (BMS) as CSV: read, convert, resample.

Two layouts are read:

- wide: one time column and one column per data point, one row per time stamp; an empty cell
  means "no new value" (change-of-value logging);
- long: the columns ``point`` (or ``name``), ``time`` and ``value`` (and optionally ``unit``),
  one row per logged value.

The separator (``,``, ``;`` or tab) and the decimal mark (``.`` or ``,``) are detected from the
header and the first rows unless given. A header may carry a column's unit in brackets,
``T_air_out [degC]`` or ``T_air_out (degC)``; ``units`` overrides it. Values are converted to
``target_units`` (the FMU's units) with :mod:`assessment.units`.

The time column is the one named ``time_column``, else the first whose header reads time,
timestamp, date, datetime, zeit, zeitstempel or datum, else the first column. Its cells are
epoch seconds (numbers), ISO 8601 date-times with an offset (``2026-10-25T02:30:00+02:00``,
``...Z``), or local date-times without one (ISO ``2026-10-25 02:30:00`` or ``25.10.2026
02:30[:00]``, or ``time_format`` for ``datetime.strptime``), which need ``timezone`` (an IANA
name such as ``Europe/Berlin``). Local times are placed with :mod:`zoneinfo`:

- a local time that does not exist (the hour skipped when DST starts) is left out and reported;
- a local time that occurs twice (the hour repeated when DST ends) is taken as the first
  occurrence until the log's local time runs backwards inside the repeated hour, and as the
  second from there on; the number of such rows is reported.

Times are seconds since 1970-01-01 UTC (float). Reading is bounded (file size, rows, line
length); a bad file raises one :class:`TrendError` naming the line and column, never quoting
the file beyond a header name the caller supplied.

:func:`resample` puts the columns on a grid of the communication step: each grid time takes the
last value logged at or before it (zero-order hold, right for change-of-value logs and for
sampled values alike). Wherever the log is silent for longer than ``max_gap`` the grid holds
NaN: gaps are cut out and reported, never interpolated across.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import numpy as np

from assessment.errors import LoopcheckError
from assessment.units import UnitError, canonical, converter

MAX_BYTES = 64 * 1024 * 1024  # file size
MAX_ROWS = 2_000_000  # data rows
MAX_LINE = 16_384  # characters per line

_TIME_NAMES = ("time", "timestamp", "date", "datetime", "zeit", "zeitstempel", "datum")
_POINT_NAMES = ("point", "name", "datapoint", "datenpunkt")
_MISSING = {"", "nan", "null", "na", "n/a", "none"}
_BOOLEAN = {"on": 1.0, "off": 0.0, "true": 1.0, "false": 0.0, "ein": 1.0, "aus": 0.0}
_LOCAL_FORMATS = ("%d.%m.%Y %H:%M:%S", "%d.%m.%Y %H:%M", "%Y/%m/%d %H:%M:%S", "%Y/%m/%d %H:%M")
_HEADER_UNIT = re.compile(r"^(.*?)\s*[\[(]\s*([^\[\]()]+?)\s*[\])]\s*$")
_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d+$")


class TrendError(LoopcheckError):
    """A trend file that cannot be used; ``line`` (1-based, the header is line 1) and
    ``column`` say where, when known."""

    code = "trend_invalid"

    def __init__(self, message: str, *, code: str, line: int | None = None, column=None):
        super().__init__(message, code=code)
        self.line = line
        self.column = column

    def to_dict(self) -> dict:
        return {**super().to_dict(), "line": self.line, "column": self.column}


@dataclass
class Trend:
    """A read trend log.

    points: name -> (t, v), t in s since the epoch (UTC, increasing, shape (n,)), v the values
    in ``units[name]`` (shape (n,)); row_times: every time stamp of the file (s, sorted), which
    tells when the logger was alive; timezone: the zone local times were read in (or None);
    notes: what the reader did that the user should know (DST, dropped rows), as sentences.
    """

    points: dict[str, tuple[np.ndarray, np.ndarray]]
    units: dict[str, str | None]
    row_times: np.ndarray
    timezone: str | None = None
    notes: list[str] = field(default_factory=list)


@dataclass
class Series:
    """Trend points on a grid: t (s since the epoch, shape (n,), t[k] = t[0] + k*step),
    values: name -> shape (n,) with NaN where the log had a gap; valid: shape (n,), True where
    every point has a value; gaps: (first, last) grid time of each run of invalid samples."""

    t: np.ndarray
    values: dict[str, np.ndarray]
    valid: np.ndarray
    step: float
    units: dict[str, str | None]
    gaps: list[tuple[float, float]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def segments(self, *, min_samples: int = 2) -> list[tuple[int, int]]:
        """Index ranges [i0, i1) of the runs of valid samples (at least ``min_samples``)."""
        return [(a, b) for a, b in runs(self.valid) if b - a >= min_samples]


def model_units(info, mapping: Mapping[str, str]) -> dict[str, str | None]:
    """point -> the unit of the FMU variable it is mapped to, as the model description
    (``assessment.fmu_description.ModelInfo``) declares it; mapping: point -> FMU variable name."""
    out = {}
    for point, variable in mapping.items():
        v = info.variable(variable)
        out[point] = None if v is None else v.unit
    return out


def iso(t: float) -> str:
    """A time (s since the epoch) as ISO 8601 in UTC."""
    return datetime.fromtimestamp(t, UTC).isoformat().replace("+00:00", "Z")


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[i0, i1) of each run of True in a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


# --------------------------------------------------------------------------- reading


def read_trend(
    path: str | os.PathLike,
    *,
    time_column: str | None = None,
    timezone: str | None = None,
    time_format: str | None = None,
    layout: str = "auto",
    points: Iterable[str] | None = None,
    units: Mapping[str, str] | None = None,
    target_units: Mapping[str, str | None] | None = None,
    separator: str | None = None,
    decimal: str | None = None,
    max_bytes: int = MAX_BYTES,
    max_rows: int = MAX_ROWS,
    max_line: int = MAX_LINE,
) -> Trend:
    """Read a trend CSV (see the module docstring).

    points: the data points to keep (None: all; a named point missing from the file is an
    error). units: point -> unit in the file (overrides the header). target_units: point ->
    unit wanted (e.g. the FMU's); None entries and unnamed points stay as read. layout:
    "wide", "long" or "auto". separator, decimal: None detects them. Raises TrendError.
    """
    path = Path(path)
    rows, sep = _rows(path, separator=separator, max_bytes=max_bytes, max_line=max_line)
    header = next(rows, None)
    if header is None or not any(c.strip() for c in header):
        raise TrendError(f"{path.name}: the file is empty", code="trend_empty", line=1)
    names, header_units = _header(header)
    wanted = None if points is None else list(points)
    named = set(wanted or ()) | set(units or ()) | set(target_units or ()) | {time_column}
    lower = [n.lower() for n in names]
    if layout == "auto":
        layout = "long" if "value" in lower and any(p in lower for p in _POINT_NAMES) else "wide"
    if layout not in ("wide", "long"):
        raise ValueError(f"layout must be 'wide', 'long' or 'auto', got {layout!r}")
    time_index = _time_index(path, names, lower, time_column)
    data = list(_bounded(rows, max_rows=max_rows, path=path))
    if not data:
        raise TrendError(f"{path.name}: no data rows after the header", code="trend_empty", line=2)
    if decimal is None:
        decimal = _detect_decimal(data, sep, time_index)
    reader = _TimeReader(path, timezone=timezone, time_format=time_format)
    if time_column is None and lower[time_index] not in _TIME_NAMES:
        _check_time_column(path, reader, data[0], time_index)
    if layout == "wide":
        raw = _wide(path, names, data, time_index, decimal, wanted, named)
        sources = {n: header_units.get(n) for n in raw}
    else:
        raw, sources = _long(path, names, lower, data, time_index, decimal, wanted)
    for name, unit in (units or {}).items():
        if name in raw:
            sources[name] = unit
    return _finish(path, raw, sources, reader, target_units or {})


def _rows(path: Path, *, separator: str | None, max_bytes: int, max_line: int):
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise TrendError(f"{path.name}: trend file not found", code="trend_not_found") from None
    if size > max_bytes:
        raise TrendError(
            f"{path.name}: the file has {size} bytes, more than the limit of {max_bytes}",
            code="trend_too_large",
        )
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("cp1252", errors="replace")
    lines = text.splitlines()
    for number, line in enumerate(lines, start=1):
        if len(line) > max_line:
            raise TrendError(
                f"{path.name}: line {number} has {len(line)} characters, more than the limit "
                f"of {max_line}",
                code="trend_line_too_long",
                line=number,
            )
    first = lines[0] if lines else ""
    sep = separator or _detect_separator(first)
    return csv.reader(lines, delimiter=sep), sep


def _detect_separator(header: str) -> str:
    counts = {s: header.count(s) for s in (";", "\t", ",")}
    best = max(counts, key=lambda s: counts[s])
    return best if counts[best] else ","


def _header(cells: list[str]) -> tuple[list[str], dict[str, str]]:
    names, found = [], {}
    for cell in cells:
        text = cell.strip()
        m = _HEADER_UNIT.match(text)
        if m and m.group(1):
            text = m.group(1).strip()
            found[text] = m.group(2)
        names.append(text)
    return names, found


def _time_index(path: Path, names: list[str], lower: list[str], time_column: str | None) -> int:
    if time_column is not None:
        if time_column not in names:
            raise TrendError(
                f"{path.name}: no time column '{time_column}' in the header",
                code="trend_no_time_column",
                line=1,
                column=time_column,
            )
        return names.index(time_column)
    for candidate in _TIME_NAMES:
        if candidate in lower:
            return lower.index(candidate)
    return 0


def _check_time_column(path: Path, reader: _TimeReader, first: tuple, index: int) -> None:
    line, row = first
    try:
        reader.parse(line, row[index] if index < len(row) else "")
    except TrendError:
        raise TrendError(
            f"{path.name}: no time column: no header reads {', '.join(_TIME_NAMES)}, and "
            f"column {index + 1} holds no time at line {line}; name the time column",
            code="trend_no_time_column",
            line=line,
        ) from None


def _bounded(rows, *, max_rows: int, path: Path):
    for count, row in enumerate(rows, start=1):
        if count > max_rows:
            raise TrendError(
                f"{path.name}: more than {max_rows} data rows", code="trend_too_many_rows"
            )
        if any(c.strip() for c in row):
            yield rows.line_num, row


def _detect_decimal(data: list, sep: str, time_index: int) -> str:
    if sep == ",":
        return "."
    for _, row in data[:200]:
        for i, cell in enumerate(row):
            if i != time_index and _DECIMAL_COMMA.match(cell.strip()):
                return ","
    return "."


def _number(cell: str, decimal: str) -> float | None:
    """The value of a cell; None for an empty or missing one; ValueError if not a number."""
    text = cell.strip()
    low = text.lower()
    if low in _MISSING:
        return None
    if low in _BOOLEAN:
        return _BOOLEAN[low]
    if decimal == ",":
        text = text.replace(",", ".")
    value = float(text)
    return value if math.isfinite(value) else None


def _label(name: str, index: int, named: set) -> str:
    """How an error names a column: its header only when the caller supplied that name."""
    return f"column '{name}'" if name in named else f"column {index + 1}"


def _wide(path, names, data, time_index, decimal, wanted, named) -> dict:
    if wanted is not None:
        missing = [p for p in wanted if p not in names]
        if missing:
            raise TrendError(
                f"{path.name}: no column '{missing[0]}' in the header",
                code="trend_unknown_column",
                line=1,
                column=missing[0],
            )
        keep = [names.index(p) for p in wanted]
    else:
        keep = [i for i in range(len(names)) if i != time_index]
    columns = {i: ([], []) for i in keep}
    for line, row in data:
        stamp = row[time_index] if time_index < len(row) else ""
        for i in keep:
            cell = row[i] if i < len(row) else ""
            try:
                value = _number(cell, decimal)
            except ValueError:
                raise TrendError(
                    f"{path.name}: line {line}, {_label(names[i], i, named)}: not a number",
                    code="trend_not_numeric",
                    line=line,
                    column=names[i] if names[i] in named else i + 1,
                ) from None
            if value is not None:
                columns[i][0].append((line, stamp))
                columns[i][1].append(value)
    return {names[i]: columns[i] for i in keep}


def _long(path, names, lower, data, time_index, decimal, wanted) -> tuple[dict, dict]:
    p_i = next((lower.index(p) for p in _POINT_NAMES if p in lower), None)
    if p_i is None or "value" not in lower:
        raise TrendError(
            f"{path.name}: a long trend needs a column of point names ({', '.join(_POINT_NAMES)})"
            " and one named value",
            code="trend_unknown_column",
            line=1,
        )
    v_i = lower.index("value")
    u_i = lower.index("unit") if "unit" in lower else None
    keep = None if wanted is None else set(wanted)
    raw: dict[str, tuple[list, list]] = {}
    sources: dict[str, str | None] = {}
    for line, row in data:
        point = row[p_i].strip() if p_i < len(row) else ""
        if keep is not None and point not in keep:
            continue
        cell = row[v_i] if v_i < len(row) else ""
        try:
            value = _number(cell, decimal)
        except ValueError:
            what = f"point '{point}'" if keep is not None else "the value column"
            raise TrendError(
                f"{path.name}: line {line}, {what}: not a number",
                code="trend_not_numeric",
                line=line,
                column=point if keep is not None else v_i + 1,
            ) from None
        stamps, values = raw.setdefault(point, ([], []))
        if value is not None:
            stamps.append((line, row[time_index] if time_index < len(row) else ""))
            values.append(value)
        if u_i is not None and u_i < len(row) and row[u_i].strip():
            sources.setdefault(point, row[u_i].strip())
    for p in wanted or ():
        if p not in raw:
            raise TrendError(
                f"{path.name}: no rows of point '{p}'", code="trend_unknown_column", column=p
            )
    for p in raw:
        sources.setdefault(p, None)
    return raw, sources


def _finish(path, raw, sources, reader, target_units) -> Trend:
    points, units, all_times = {}, {}, []
    for name, (stamps, values) in raw.items():
        t, keep = reader.times(stamps, name)
        v = np.asarray(values, dtype=float)[keep]
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
        last = np.ones(t.size, dtype=bool)  # a repeated time stamp: the last value wins
        last[:-1] = t[1:] != t[:-1]
        t, v = t[last], v[last]
        target = target_units.get(name)
        try:
            v = converter(sources.get(name), target)(v)
        except UnitError as exc:
            raise TrendError(
                f"{path.name}: point '{name}': {exc.message}", code=exc.code, column=name
            ) from None
        points[name] = (t, v)
        units[name] = canonical(target) if target else _canonical_or_none(sources.get(name))
        all_times.append(t)
    row_times = np.unique(np.concatenate(all_times)) if all_times else np.empty(0)
    return Trend(points, units, row_times, timezone=reader.zone_name, notes=reader.notes())


def _canonical_or_none(unit: str | None) -> str | None:
    try:
        return canonical(unit)
    except UnitError:
        return unit


# --------------------------------------------------------------------------- time stamps


class _TimeReader:
    """Turns the time cells of one point into seconds since the epoch (see the module doc)."""

    def __init__(self, path: Path, *, timezone: str | None, time_format: str | None):
        self.path = path
        self.time_format = time_format
        self.zone_name = timezone
        try:
            self.zone = ZoneInfo(timezone) if timezone else None
        except (ZoneInfoNotFoundError, ValueError):
            raise TrendError(
                f"unknown time zone '{timezone}' (give an IANA name such as Europe/Berlin)",
                code="trend_timezone",
            ) from None
        self.skipped: dict[int, None] = {}  # lines of local times that do not exist
        self.repeated: dict[int, None] = {}  # lines in the hour repeated

    def notes(self) -> list[str]:
        out = []
        if self.skipped:
            lines = list(self.skipped)
            out.append(
                f"{len(lines)} row(s) at local times that do not exist in {self.zone_name} "
                f"(the hour skipped when daylight saving time starts) were left out: lines "
                f"{lines[0]}-{lines[-1]}"
            )
        if self.repeated:
            out.append(
                f"{len(self.repeated)} row(s) fall in the hour {self.zone_name} repeats when daylight "
                "saving time ends; they were placed by the order of the log"
            )
        return out

    def _bad(self, line: int, what: str) -> TrendError:
        return TrendError(
            f"{self.path.name}: line {line}, time column: {what}",
            code="trend_bad_time",
            line=line,
            column="time",
        )

    def parse(self, line: int, cell: str) -> float | datetime:
        text = cell.strip()
        try:
            return float(text)
        except ValueError:
            pass
        if self.time_format:
            try:
                return datetime.strptime(text, self.time_format)
            except ValueError:
                raise self._bad(line, "not a date-time in the given time_format") from None
        try:
            return datetime.fromisoformat(text)
        except ValueError:
            pass
        for fmt in _LOCAL_FORMATS:
            try:
                return datetime.strptime(text, fmt)
            except ValueError:
                continue
        raise self._bad(line, "not a date-time (ISO 8601, dd.mm.yyyy HH:MM[:SS]) or epoch seconds")

    def times(self, stamps: list[tuple[int, str]], name: str) -> tuple[np.ndarray, np.ndarray]:
        """(t, keep): seconds since the epoch of the kept stamps and the mask of kept ones."""
        out = np.empty(len(stamps))
        keep = np.ones(len(stamps), dtype=bool)
        previous: datetime | None = None
        second = False  # inside the repeated hour, past the point where local time ran back
        for k, (line, cell) in enumerate(stamps):
            value = self.parse(line, cell)
            if isinstance(value, float):
                out[k] = value
                continue
            if value.tzinfo is not None:
                out[k] = value.timestamp()
                continue
            if self.zone is None:
                raise self._bad(line, "a local time without an offset; give the trend's time zone")
            t, kind = self._local(value, previous, second)
            if kind == "skipped":
                keep[k] = False
                self.skipped[line] = None
                continue
            second = kind == "second"
            if kind != "plain":
                self.repeated[line] = None
            previous = value
            out[k] = t
        return out[keep], keep

    def _local(self, naive: datetime, previous: datetime | None, second: bool):
        first = naive.replace(tzinfo=self.zone, fold=0)
        later = naive.replace(tzinfo=self.zone, fold=1)
        back = first.astimezone(UTC).astimezone(self.zone).replace(tzinfo=None)
        if back != naive:
            return math.nan, "skipped"
        if first.utcoffset() == later.utcoffset():
            return first.timestamp(), "plain"
        if second or (previous is not None and naive < previous):
            return later.timestamp(), "second"
        return first.timestamp(), "first"


# --------------------------------------------------------------------------- resampling


def resample(
    trend: Trend,
    *,
    step: float,
    max_gap: float,
    points: Iterable[str] | None = None,
    change_of_value: Iterable[str] = (),
    start: float | None = None,
    stop: float | None = None,
) -> Series:
    """The points on a grid of ``step`` (s) from ``start`` to ``stop`` (s since the epoch;
    None: the first and last whole multiple of the step inside the log).

    Each grid time holds the last value logged at or before it. A grid time inside an
    interval between two samples of the point longer than ``max_gap`` (s) is NaN; for the
    points named in ``change_of_value`` (which log only when they change) the interval is that
    between two rows of the file, any point, since such a point's silence means "unchanged".
    Before a point's first sample the grid is NaN too.
    """
    if not (step > 0 and max_gap > 0):
        raise ValueError(f"step and max_gap must be > 0, got {step}, {max_gap}")
    names = list(trend.points) if points is None else list(points)
    cov = set(change_of_value)
    if not names or trend.row_times.size == 0:
        raise TrendError("the trend holds no values", code="trend_empty")
    t_first = max(float(trend.points[n][0][0]) for n in names if trend.points[n][0].size)
    t_last = float(trend.row_times[-1])
    start = math.ceil(t_first / step - 1e-9) * step if start is None else float(start)
    stop = math.floor(t_last / step + 1e-9) * step if stop is None else float(stop)
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n < 2:
        raise TrendError("the trend spans less than two communication steps", code="trend_empty")
    grid = start + step * np.arange(n)
    values, valid = {}, np.ones(n, dtype=bool)
    for name in names:
        t, v = trend.points[name]
        col = _hold(grid, t, v)
        stamps = trend.row_times if name in cov else t
        col[_in_gaps(grid, stamps, max_gap)] = math.nan
        values[name] = col
        valid &= np.isfinite(col)
    gaps = [(float(grid[a]), float(grid[b - 1])) for a, b in runs(~valid)]
    notes = list(trend.notes)
    for a, b in gaps:
        notes.append(f"gap from {iso(a)} to {iso(b)} cut out")
    units = {k: trend.units.get(k) for k in names}
    return Series(grid, values, valid, float(step), units, gaps, notes)


def _hold(grid: np.ndarray, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(t, grid + 1e-6, side="right") - 1
    out = np.where(idx >= 0, v[np.clip(idx, 0, None)], math.nan) if t.size else grid * math.nan
    return out.astype(float)


def _in_gaps(grid: np.ndarray, stamps: np.ndarray, max_gap: float) -> np.ndarray:
    """Grid times strictly inside an interval of ``stamps`` longer than max_gap, or after
    the last stamp by more than max_gap."""
    inside = np.zeros(grid.size, dtype=bool)
    if stamps.size == 0:
        return ~inside
    wide = np.flatnonzero(np.diff(stamps) > max_gap)
    for i in wide:
        a, b = stamps[i], stamps[i + 1]
        inside |= (grid > a + 1e-6) & (grid < b - 1e-6)
    inside |= grid > stamps[-1] + max_gap
    return inside
