"""Trend logs of a building management system (BMS) as CSV: read, convert, resample.

Two layouts are read:

- wide: one time column and one column per data point, one row per time stamp; an empty cell
  means "no new value" (change-of-value logging);
- long: a point, a time and a value column (and optionally a unit column), one row per logged
  value; the headers read in English or German (``point``/``name``/``tag``/``datenpunkt``,
  ``time``/``zeit``, ``value``/``wert``, ``unit``/``einheit``, ...). The rows of a unit other
  than a point's first are converted to it.

The text is UTF-8 or cp1252 (with or without a byte order mark) or UTF-16. The separator
(``,``, ``;`` or tab) and the decimal mark (``.`` or ``,``) are detected over the whole file
unless given; numbers with thousands grouping are read as such and reported
(:mod:`assessment.measured.trend_numbers`). A header may carry a column's unit in brackets,
``T_air_out [degC]`` or ``T_air_out (degC)``; ``units`` overrides it. Values are converted to
``target_units`` (the FMU's units) with :mod:`assessment.measured.units`.

The time column is the one named ``time_column``, else the first whose header reads time,
timestamp, date, datetime, zeit, zeitstempel, datum (and a few more), else the first column. Its cells are
epoch seconds (numbers), ISO 8601 date-times with an offset (``2026-10-25T02:30:00+02:00``,
``...Z``), or local date-times without one (ISO ``2026-10-25 02:30:00`` or ``25.10.2026
02:30[:00]``, or ``time_format`` for ``datetime.strptime``), which need ``timezone`` (an IANA
name such as ``Europe/Berlin``). Local times are placed with :mod:`zoneinfo`:

- a local time that does not exist (the hour skipped when DST starts) is left out and reported;
- a local time that occurs twice (the hour repeated when DST ends) is taken as the first
  occurrence until the log's local time runs backwards inside the repeated hour, and as the
  second from there on; the number of such rows is reported. The order is that of all rows
  in a wide file (so a point logged on change of value is placed right), of each point's rows
  in a long one.

Time must run forward: a row whose time is before the one before it, and two rows with one
time stamp, are refused with their lines unless ``order="sort"`` or ``duplicates="mean"``.
Each row's time stamp is parsed once (:mod:`assessment.measured.trend_clock`).

Times are seconds since 1970-01-01 UTC (float). Reading is bounded (file size, rows, line
length); a bad file raises one :class:`TrendError` naming the line and column, never quoting
the file beyond a header name the caller supplied.

:func:`resample` puts the columns on a grid of the communication step: each grid time takes the
last value logged at or before it (zero-order hold, right for change-of-value logs and for
sampled values alike). Wherever the log is silent for longer than ``max_gap`` the grid holds
NaN: gaps are cut out and reported, never interpolated across.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from assessment.measured.trend_reader import (
    Options,
    Read,
    header,
    long_columns,
    read_long,
    read_wide,
)
from assessment.measured.trend_text import TrendError, scan
from assessment.measured.units import UnitError, canonical, converter

__all__ = [
    "Series",
    "Trend",
    "TrendError",
    "change_of_value_candidates",
    "iso",
    "model_units",
    "read_trend",
    "resample",
    "runs",
]

MAX_BYTES = 64 * 1024 * 1024  # file size
MAX_ROWS = 2_000_000  # data rows
MAX_LINE = 16_384  # characters per line


@dataclass
class Trend:
    """A read trend log.

    points: name -> (t, v), t in s since the epoch (UTC, increasing, shape (n,)), v the values
    in ``units[name]`` (shape (n,)); row_times: every time stamp of the file (s, sorted), which
    tells when the logger was alive; timezone: the zone local times were read in (or None);
    notes: what the reader did that the user should know (DST, dropped rows), as sentences;
    found: how the file was read ({"layout", "separator", "decimal", "encoding",
    "time_column", "time_format"}).
    """

    points: dict[str, tuple[np.ndarray, np.ndarray]]
    units: dict[str, str | None]
    row_times: np.ndarray
    timezone: str | None = None
    notes: list[str] = field(default_factory=list)
    found: dict = field(default_factory=dict)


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
    (``assessment.fmi.fmu_description.ModelInfo``) declares it; mapping: point -> FMU variable name."""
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
    name: str | None = None,
    time_column: str | None = None,
    timezone: str | None = None,
    time_format: str | None = None,
    layout: str = "auto",
    points: Iterable[str] | None = None,
    units: Mapping[str, str] | None = None,
    target_units: Mapping[str, str | None] | None = None,
    separator: str | None = None,
    decimal: str | None = None,
    order: str = "refuse",
    duplicates: str = "refuse",
    max_bytes: int = MAX_BYTES,
    max_rows: int = MAX_ROWS,
    max_line: int = MAX_LINE,
) -> Trend:
    """Read a trend CSV (see the module docstring).

    name: how messages name the file (default: the path's file name; give the uploaded
    file's name when ``path`` is a temporary copy). points: the data points to keep (None:
    all; a named point missing from the file is an error). units: point -> unit in the file
    (overrides the header). target_units: point -> unit wanted (e.g. the FMU's); None entries
    and unnamed points stay as read. layout: "wide", "long" or "auto". separator, decimal:
    None detects them over the whole file. order: "refuse" a row whose time runs back, or
    "sort" the rows by time; duplicates: "refuse" two rows with one time stamp, or "mean"
    (the values at a stamp averaged). Raises TrendError.
    """
    path = Path(path)
    label = name or path.name
    raw = _bytes(path, label, max_bytes)
    table = scan(raw, name=label, separator=separator, max_line=max_line)
    del raw
    if table.rows.size > max_rows:
        raise TrendError(f"{label}: more than {max_rows} data rows", code="trend_too_many_rows")
    names, header_units = header(table.header)
    if table.rows.size == 0:
        raise TrendError(f"{label}: no data rows after the header", code="trend_empty", line=2)
    wanted = None if points is None else list(points)
    named = set(wanted or ()) | set(units or ()) | set(target_units or ()) | {time_column}
    columns = long_columns(names)
    if layout not in ("wide", "long", "auto"):
        raise ValueError(f"layout must be 'wide', 'long' or 'auto', got {layout!r}")
    if decimal not in (None, ".", ","):
        raise ValueError(f"decimal must be '.' or ',', got {decimal!r}")
    options = Options(label, timezone, time_column, time_format, decimal, order, duplicates)
    if layout == "long" or (layout == "auto" and columns is not None):
        if columns is None:
            raise TrendError(
                f"{label}: no point and value columns in the header of a long layout",
                code="trend_unknown_column",
                line=1,
            )
        found = read_long(table, names, columns, wanted, named, options)
    else:
        found = read_wide(table, names, header_units, wanted, named, options)
    for point, unit in (units or {}).items():
        if point in found.points:
            found.sources[point] = unit
    return _finish(label, found, timezone, target_units or {})


def _bytes(path: Path, label: str, max_bytes: int) -> bytes:
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise TrendError(f"{label}: trend file not found", code="trend_not_found") from None
    if size > max_bytes:
        raise TrendError(
            f"{label}: the file has {size} bytes, more than the limit of {max_bytes}",
            code="trend_too_large",
        )
    return path.read_bytes()


def _finish(label: str, found: Read, timezone, target_units) -> Trend:
    points, units = {}, {}
    for name, (t, v) in found.points.items():
        target = target_units.get(name)
        try:
            v = converter(found.sources.get(name), target)(v)
        except UnitError as exc:
            raise TrendError(
                f"{label}: point '{name}': {exc.message}", code=exc.code, column=name
            ) from None
        points[name] = (t, v)
        units[name] = canonical(target) if target else _canonical_or_none(found.sources.get(name))
    return Trend(
        points, units, found.row_times, timezone=timezone, notes=found.notes, found=found.found
    )


def _canonical_or_none(unit: str | None) -> str | None:
    try:
        return canonical(unit)
    except UnitError:
        return unit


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
    notes = list(trend.notes)
    for name in names:
        t, v = trend.points[name]
        col = _hold(grid, t, v)
        once = t.size == 1 and name not in cov
        if once:
            notes.append(
                f"point '{name}' is logged once ({iso(float(t[0]))}): held constant at "
                f"{float(v[0]):g} from there on, as a point logged on change of value"
            )
        stamps = trend.row_times if name in cov or once else t
        col[_in_gaps(grid, stamps, max_gap)] = math.nan
        values[name] = col
        valid &= np.isfinite(col)
    gaps = [(float(grid[a]), float(grid[b - 1])) for a, b in runs(~valid)]
    for a, b in gaps:
        notes.append(f"gap from {iso(a)} to {iso(b)} cut out")
    units = {k: trend.units.get(k) for k in names}
    return Series(grid, values, valid, float(step), units, gaps, notes)


def change_of_value_candidates(
    trend: Trend, *, max_gap: float, declared: Iterable[str] = ()
) -> dict[str, int]:
    """Points that look logged on change of value: silent longer than ``max_gap`` (s) while
    other points log, and a new value at nearly every sample (90 % of them differ from the
    one before). point -> the number of such silences (the gaps declaring it would close)."""
    out = {}
    for name, (t, v) in trend.points.items():
        if name in set(declared) or t.size < 2:
            continue
        long = np.flatnonzero(np.diff(t) > max_gap)
        if long.size == 0 or np.mean(np.diff(v) != 0) < 0.9:
            continue
        inside = np.searchsorted(trend.row_times, t[long + 1]) - np.searchsorted(
            trend.row_times, t[long], side="right"
        )
        silences = int(np.count_nonzero(inside > 0))
        if silences:
            out[name] = silences
    return out


def _hold(grid: np.ndarray, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(t, grid + 1e-6, side="right") - 1
    out = np.where(idx >= 0, v[np.clip(idx, 0, None)], math.nan) if t.size else grid * math.nan
    return out.astype(float)


def _in_gaps(grid: np.ndarray, stamps: np.ndarray, max_gap: float) -> np.ndarray:
    """Grid times strictly inside an interval of ``stamps`` longer than max_gap, or after
    the last stamp by more than max_gap."""
    if stamps.size == 0:
        return np.ones(grid.size, dtype=bool)
    i = np.searchsorted(stamps, grid, side="right") - 1  # the stamp at or before each time
    nxt = np.minimum(i + 1, stamps.size - 1)
    a, b = stamps[np.maximum(i, 0)], stamps[nxt]
    inside = (i >= 0) & (nxt > i) & (b - a > max_gap) & (grid > a + 1e-6) & (grid < b - 1e-6)
    return inside | (grid > stamps[-1] + max_gap)
