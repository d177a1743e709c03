"""Input functions of a scenario (schema ``$defs/signal``) -> time series.

A signal spec is a dict such as ``{"function": "step", "initial": 291.5, "final": {"min": 290,
"max": 298}}``. Its parameters are numbers (fixed) or ranges ``{min, max}`` that the DOE samples.
The life of a spec: :func:`varied_parameters` lists the ranges (the DOE dimensions),
:func:`resolve` replaces them with the sampled numbers, :func:`evaluate` turns the resolved spec
into values at the simulation times. A ``csv`` spec is a measured series, used as is.

Times are absolute simulation times in s; values are in the unit of the FMU input (SI).
"""

from __future__ import annotations

import csv
import io
import math
import os
import stat
from array import array
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from assessment.errors import ConfigError, ConfigIssue

#: The numeric parameters of each function, in a fixed order: the order of the DOE dimensions
#: does not depend on the key order of the JSON file.
PARAMETERS: dict[str, tuple[str, ...]] = {
    "constant": ("value",),
    "step": ("initial", "final", "time"),
    "ramp": ("initial", "final", "time", "duration"),
    "sine": ("offset", "amplitude", "period", "phase", "time"),
    "pulse": ("low", "high", "period", "width", "time"),
    "csv": (),
}

#: Optional parameters and their defaults; ``time`` defaults to the initialization time.
DEFAULTS: dict[str, float] = {"phase": 0.0}

#: Parameters that must stay above zero (or at least zero) for any sampled value.
_POSITIVE = {"period"}
_NON_NEGATIVE = {"duration", "width", "time"}


@dataclass(frozen=True)
class _Table:
    """A csv column: strictly increasing times (s, shape (m,)) and values (shape (m,))."""

    time: np.ndarray
    value: np.ndarray


def _is_range(value: Any) -> bool:
    return isinstance(value, dict) and "min" in value and "max" in value


def _function(spec: dict) -> str:
    name = spec.get("function")
    if name not in PARAMETERS:
        raise ValueError(f"unknown signal function {name!r}; expected one of {sorted(PARAMETERS)}")
    return name


def varied_parameters(spec: dict, *, pointer: str = "") -> dict[str, tuple[float, float]]:
    """The ranges of one signal spec: parameter name -> (lo, hi), in the order of ``PARAMETERS``.

    Fixed numbers and omitted parameters are left out. A range with min > max raises
    :class:`ConfigError` at ``{pointer}/{name}``.
    """
    ranges: dict[str, tuple[float, float]] = {}
    for name in PARAMETERS[_function(spec)]:
        value = spec.get(name)
        if _is_range(value):
            lo, hi = float(value["min"]), float(value["max"])
            if not lo <= hi:
                raise ConfigError(
                    [
                        ConfigIssue(
                            f"{pointer}/{name}", f"min ({lo:g}) is greater than max ({hi:g})."
                        )
                    ]
                )
            ranges[name] = (lo, hi)
    return ranges


def resolve(spec: dict, values: dict[str, float]) -> dict:
    """The spec with each range replaced by its sampled number from ``values`` (name -> number).

    Every range must have a value, and ``values`` may hold nothing else: a mismatch means the
    DOE and the spec disagree, a programming error (ValueError). The input is not modified.
    """
    ranges = varied_parameters(spec)
    missing = [name for name in ranges if name not in values]
    extra = [name for name in values if name not in ranges]
    if missing or extra:
        raise ValueError(
            f"values for {spec['function']} signal do not match its ranges: "
            f"missing {missing}, unexpected {extra}"
        )
    resolved = dict(spec)
    for name in ranges:
        resolved[name] = float(values[name])
    return resolved


def check_spec(spec: dict, *, pointer: str = "", base_dir: Path | None = None) -> list[ConfigIssue]:
    """Every problem of one signal spec that the schema cannot express, with its JSON pointer.

    Ranges with min > max; a period that can be <= 0; a duration, width or time that can be
    negative; a width longer than the period; for csv: the file and its columns (read once).
    An empty list means the spec can be evaluated for every value the DOE may draw.
    """
    function = _function(spec)
    issues, lows, highs = _parameter_issues(spec, function, pointer)
    if function == "pulse" and "width" in highs and "period" in lows:
        if highs["width"] > lows["period"]:
            issues.append(
                ConfigIssue(
                    f"{pointer}/width",
                    f"The pulse width (up to {highs['width']:g} s) can exceed the period "
                    f"(from {lows['period']:g} s).",
                )
            )
    if function == "csv":
        try:
            _read_table(spec, base_dir=base_dir, pointer=pointer)
        except ConfigError as error:
            issues.extend(error.issues)
    return issues


def _parameter_issues(
    spec: dict, function: str, pointer: str
) -> tuple[list[ConfigIssue], dict[str, float], dict[str, float]]:
    """(issues, lowest, highest values) of the function's parameters that ``spec`` gives: a
    range with min > max, a period that can be <= 0, a duration that can be negative."""
    issues: list[ConfigIssue] = []
    lows: dict[str, float] = {}
    highs: dict[str, float] = {}
    for name in PARAMETERS[function]:
        value = spec.get(name)
        if value is None:
            continue
        if _is_range(value):
            lo, hi = float(value["min"]), float(value["max"])
            if not lo <= hi:
                issues.append(
                    ConfigIssue(f"{pointer}/{name}", f"min ({lo:g}) is greater than max ({hi:g}).")
                )
                continue
        else:
            lo = hi = float(value)
        lows[name], highs[name] = lo, hi
        if name in _POSITIVE and not lo > 0:
            issues.append(ConfigIssue(f"{pointer}/{name}", f"The {name} must be above 0 s."))
        if name in _NON_NEGATIVE and not lo >= 0:
            issues.append(ConfigIssue(f"{pointer}/{name}", f"The {name} must not be negative."))
    return issues, lows, highs


def evaluate(
    spec: dict,
    t: np.ndarray,
    *,
    default_time: float,
    base_dir: Path | None = None,
    pointer: str = "",
) -> np.ndarray:
    """Values of a resolved spec at absolute times ``t`` (s, shape (n,)) -> shape (n,).

    ``default_time`` (s) is used where the spec omits ``time`` (the initialization time).
    Functions, with T = time:
      constant: value.
      step: initial for t < T, final for t >= T.
      ramp: initial for t <= T, linear to final over duration, final for t >= T + duration
            (duration 0 is a step).
      sine: offset for t < T, then offset + amplitude * sin(2 pi (t - T) / period + phase).
      pulse: low for t < T, then high during the first ``width`` s of every period, else low.
      csv: the column ``column`` over ``time_column`` of the file (header row), interpolated
           linearly or held (zero-order hold); the end values are held outside the table.
    csv errors (missing file or column, bad numbers, time not strictly increasing, a file beyond
    MAX_CSV_BYTES, MAX_CSV_ROWS or MAX_CSV_LINE) raise :class:`ConfigError` naming the file (or
    the uploaded series) and the column, at ``{pointer}/file`` (``{pointer}/series``) or
    ``{pointer}/column``; no message quotes the file's content.
    """
    t = np.asarray(t, dtype=float)
    function = _function(spec)
    if function == "csv":
        table = _read_table(spec, base_dir=base_dir, pointer=pointer)
        if spec.get("interpolation", "linear") == "hold":
            # The last row at or before t; before the first row the first value is held.
            index = np.searchsorted(table.time, t, side="right") - 1
            return table.value[np.clip(index, 0, table.value.size - 1)]
        return np.interp(t, table.time, table.value)

    p = _numbers(spec, default_time=default_time)
    start = p.get("time", default_time)
    if function == "constant":
        return np.full(t.shape, p["value"])
    if function == "step":
        return np.where(t < start, p["initial"], p["final"])
    if function == "ramp":
        duration = p["duration"]
        if duration <= 0:
            return np.where(t < start, p["initial"], p["final"])
        fraction = np.clip((t - start) / duration, 0.0, 1.0)
        return p["initial"] + (p["final"] - p["initial"]) * fraction
    if function == "sine":
        wave = p["offset"] + p["amplitude"] * np.sin(
            2.0 * math.pi * (t - start) / p["period"] + p["phase"]
        )
        return np.where(t < start, p["offset"], wave)
    # pulse
    phase = np.mod(t - start, p["period"])
    return np.where((t >= start) & (phase < p["width"]), p["high"], p["low"])


def _numbers(spec: dict, *, default_time: float) -> dict[str, float]:
    """The numeric parameters of a resolved spec, with defaults filled in."""
    numbers: dict[str, float] = {}
    for name in PARAMETERS[spec["function"]]:
        value = spec.get(name)
        if value is None:
            if name == "time":
                value = default_time
            elif name in DEFAULTS:
                value = DEFAULTS[name]
            else:
                raise ValueError(f"{spec['function']} signal lacks the parameter {name!r}")
        if _is_range(value):
            raise ValueError(f"{spec['function']} signal parameter {name!r} is not resolved")
        numbers[name] = float(value)
    return numbers


# --------------------------------------------------------------------------- csv series

#: Bounds of a csv series, checked while it is read: bytes of the file, data rows, characters
#: of one line. A file beyond any of them is refused; nothing is read past the byte bound, so a
#: device or an endless file costs at most that much memory.
MAX_CSV_BYTES = 50 * 1024**2
MAX_CSV_ROWS = 1_000_000
MAX_CSV_LINE = 65_536

# Tables read, keyed by (device, inode, modification time, size, columns): a scenario set reads
# each file once, an edited file is read again, and at most _CACHE_SIZE tables are kept.
_TABLE_CACHE: OrderedDict[tuple, _Table] = OrderedDict()
_CACHE_SIZE = 16


def _source(spec: dict) -> str:
    """How messages name a series: its upload id, else the path as the config gives it.

    Messages never quote what the file holds (not even its header): a path may point at any
    file the process can read.
    """
    if spec.get("series") is not None:
        return f"uploaded series {spec['series']}"
    return f"csv file {str(spec['file'])!r}"


@dataclass(frozen=True)
class CsvInfo:
    """What a csv series file holds: the names of its header row and its number of data rows."""

    columns: tuple[str, ...]
    n_rows: int


def describe_csv(path: str | os.PathLike, *, name: str | None = None) -> CsvInfo:
    """The header and the number of data rows of a csv series file, read within the bounds.

    Raises :class:`ConfigError` at ``/file`` when the file cannot be a series: not a regular
    file, beyond a bound, not UTF-8 csv, no header row, a column name that is empty or given
    twice, no data row. The checks of :func:`check_spec` that need a config (the time column's
    numbers, strictly increasing) are made when a config names the file. Messages call the
    file ``name`` (default: its file name).
    """
    fail = _failure("", "file", f"csv file {name or Path(path).name!r}")
    with _opened(Path(path), fail) as (handle, _info):
        data = _read_bounded(handle, fail)
    rows = _rows(data, fail)
    header = next(rows, None)
    if header is None:
        raise fail("file", "is empty.")
    columns = tuple(cell.strip() for cell in header[1])
    if "" in columns or len(set(columns)) < len(columns):
        raise fail("file", "has an empty or repeated column name in its header row.")
    n_rows = sum(1 for _ in rows)
    if not n_rows:
        raise fail("file", "has a header but no rows.")
    return CsvInfo(columns=columns, n_rows=n_rows)


def _failure(pointer: str, where: str, source: str):
    """fail(at, phrase) -> ConfigError "The {source} {phrase}" at ``{pointer}/{at}``; ``at``
    "file" stands for ``where`` (the spec's "file" or "series")."""

    def fail(at: str, phrase: str) -> ConfigError:
        at = where if at == "file" else at
        return ConfigError([ConfigIssue(f"{pointer}/{at}", f"The {source} {phrase}")])

    return fail


def _read_table(spec: dict, *, base_dir: Path | None, pointer: str) -> _Table:
    where = "series" if spec.get("series") is not None else "file"
    fail = _failure(pointer, where, _source(spec))
    if "file" not in spec:
        raise fail("file", "is stored by the web app; outside it, name the csv file in 'file'.")
    path = Path(spec["file"])
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    column = spec["column"]
    time_column = spec.get("time_column", "time")
    with _opened(path, fail) as (handle, info):
        key = (info.st_dev, info.st_ino, info.st_mtime_ns, info.st_size, column, time_column)
        table = _TABLE_CACHE.get(key)
        if table is not None:
            _TABLE_CACHE.move_to_end(key)
            return table
        data = _read_bounded(handle, fail)
    table = _parse_table(data, fail, column=column, time_column=time_column)
    if len(data) == info.st_size:  # a file whose size says what it holds can be cached
        _TABLE_CACHE[key] = table
        while len(_TABLE_CACHE) > _CACHE_SIZE:
            _TABLE_CACHE.popitem(last=False)
    return table


@contextmanager
def _opened(path: Path, fail) -> Iterator[tuple[BinaryIO, os.stat_result]]:
    """The open file and its status, once it is known to be a regular file within the bound."""
    try:
        # Non-blocking, so that opening a FIFO returns at once (it is then refused below).
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise fail("file", "does not exist.") from None
    except OSError as error:
        raise fail("file", f"cannot be opened ({error.strerror}).") from None
    with os.fdopen(fd, "rb") as handle:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise fail("file", "is not a regular file.")
        if info.st_size > MAX_CSV_BYTES:
            raise fail("file", f"is larger than {_size(MAX_CSV_BYTES)}.")
        yield handle, info


def _read_bounded(handle: BinaryIO, fail) -> bytes:
    try:
        data = handle.read(MAX_CSV_BYTES + 1)
    except OSError as error:
        raise fail("file", f"cannot be read ({error.strerror}).") from None
    if len(data) > MAX_CSV_BYTES:  # a file that reports no size (e.g. under /proc)
        raise fail("file", f"is larger than {_size(MAX_CSV_BYTES)}.")
    return data


def _size(n: int) -> str:
    return f"{n / 1024**2:g} MB" if n >= 1024**2 else f"{n} bytes"


def _rows(data: bytes, fail) -> Iterator[tuple[int, list[str]]]:
    """(line number, cells) of each row that is not blank: the header row first, then at most
    MAX_CSV_ROWS data rows; a line over MAX_CSV_LINE characters fails."""

    def lines() -> Iterator[str]:
        for number, line in enumerate(io.StringIO(text, newline=""), start=1):
            if len(line) > MAX_CSV_LINE:
                raise fail(
                    "file", f"has a line longer than {MAX_CSV_LINE} characters (line {number})."
                )
            yield line

    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise fail("file", "is not UTF-8 text.") from None
    reader = csv.reader(lines())
    n = 0
    try:
        for row in reader:
            if not any(cell.strip() for cell in row):
                continue
            if n > MAX_CSV_ROWS:
                raise fail("file", f"has more than {MAX_CSV_ROWS} data rows.")
            n += 1
            yield reader.line_num, row
    except csv.Error:
        raise fail("file", f"cannot be read as csv (line {reader.line_num}).") from None


def _parse_table(data: bytes, fail, *, column: str, time_column: str) -> _Table:
    """The columns ``time_column`` and ``column`` of csv bytes with a header row."""
    rows = _rows(data, fail)
    first = next(rows, None)
    if first is None:
        raise fail("file", "is empty.")
    header = [cell.strip() for cell in first[1]]
    for name, at in ((time_column, "time_column"), (column, "column")):
        if name not in header:
            raise fail(at, f"has no column {name!r} in its header row.")
    i_time, i_value = header.index(time_column), header.index(column)
    times: array = array("d")
    values: array = array("d")
    for line, row in rows:
        try:
            t, v = float(row[i_time]), float(row[i_value])
        except (IndexError, ValueError):
            raise fail(
                "file", f"holds no number in column {time_column!r} or {column!r} (row {line})."
            ) from None
        if not (math.isfinite(t) and math.isfinite(v)):
            raise fail(
                "file",
                f"holds a value that is not finite in column {time_column!r} or {column!r} "
                f"(row {line}).",
            )
        if times and not t > times[-1]:
            raise fail(
                "file",
                f"has a time column {time_column!r} that is not strictly increasing "
                f"(row {line}); column {column!r} cannot be interpolated.",
            )
        times.append(t)
        values.append(v)
    if not times:
        raise fail("file", "has a header but no rows.")
    return _Table(time=np.frombuffer(times, dtype=float), value=np.frombuffer(values, dtype=float))
