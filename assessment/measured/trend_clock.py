"""Time stamps of a trend: each row's cell parsed once, with numpy, to seconds since the epoch.

Cells are epoch seconds, ISO 8601 date-times (with an offset or ``Z``, or local), ``dd.mm.yyyy
HH:MM[:SS]``, ``yyyy/mm/dd HH:MM[:SS]``, or a ``time_format`` for ``datetime.strptime`` (read
one by one). Rows are grouped by the shape of their cell (where the digits are); each shape is
matched once against the formats and all its rows are converted at once.

Local times (no offset) need an IANA time zone. Every hour of local time the log touches is
looked up once; only the rows in an hour holding a change of the zone's offset are placed one
by one, in the order of the log (``order``: all rows for a wide file, each point's rows for a
long one):

- a local time that does not exist (the hour skipped when DST starts) is left out and reported;
- a local time that occurs twice (the hour repeated when DST ends) is taken as the first
  occurrence until the log's local time runs backwards inside the repeated hour, and as the
  second from there on.
"""

from __future__ import annotations

import math
import re
from datetime import UTC, datetime, timedelta
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import numpy as np

from assessment.measured.trend_text import Table, TrendError, matrix

_EPOCH = datetime(1970, 1, 1)
_FORMATS = (
    re.compile(
        r"^(?P<Y>\d{4})-(?P<m>\d{2})-(?P<d>\d{2})[T ](?P<H>\d{2}):(?P<M>\d{2})"
        r"(?::(?P<S>\d{2})(?:[.,](?P<f>\d{1,9}))?)?"
        r"\s*(?:(?P<Z>Z)|(?P<oh>[+-]\d{2}):?(?P<om>\d{2}))?$"
    ),
    re.compile(
        r"^(?P<d>\d{1,2})\.(?P<m>\d{1,2})\.(?P<Y>\d{4})[ T,]+(?P<H>\d{1,2}):(?P<M>\d{2})"
        r"(?::(?P<S>\d{2})(?:[.,](?P<f>\d{1,9}))?)?$"
    ),
    re.compile(
        r"^(?P<Y>\d{4})/(?P<m>\d{1,2})/(?P<d>\d{1,2})[ T]+(?P<H>\d{1,2}):(?P<M>\d{2})"
        r"(?::(?P<S>\d{2})(?:[.,](?P<f>\d{1,9}))?)?$"
    ),
    re.compile(r"^(?P<e>[+-]?\d+(?:\.\d+)?)$"),
)
_DIGIT_MARK = 1  # the digits of a cell's shape
MAX_SHAPES = 64
CHUNK_ROWS = 1 << 18  # rows of time stamps parsed at once


def zone_of(timezone: str | None) -> ZoneInfo | None:
    try:
        return ZoneInfo(timezone) if timezone else None
    except (ZoneInfoNotFoundError, ValueError):
        raise TrendError(
            f"unknown time zone '{timezone}' (give an IANA name such as Europe/Berlin)",
            code="trend_timezone",
        ) from None


class Stamps:
    """The time cells of a table's data rows: per row the seconds since the epoch, either UTC
    (``utc`` True) or local wall-clock time read as if it were UTC."""

    def __init__(self, table: Table, column: int, *, time_format: str | None):
        self.table = table
        self.start, self.end = table.bounds(column)
        self.seconds = np.full(self.start.size, math.nan)
        self.utc = np.zeros(self.start.size, dtype=bool)
        self.numeric = False
        if time_format:
            self._strptime(time_format)
        else:
            self._by_shape()

    def kind(self) -> str:
        """'epoch seconds', 'ISO 8601 with an offset', 'local time' or a mix of them."""
        if self.utc.size and not self.utc.any():
            return "local time"
        if self.utc.all():
            return "epoch seconds" if self.numeric else "ISO 8601 with an offset"
        return "local time and times with an offset"

    def bad(self, k: int, what: str) -> TrendError:
        line = int(self.table.lines[k])
        return TrendError(
            f"{self.table.name}: line {line}, time column: {what}",
            code="trend_bad_time",
            line=line,
            column="time",
        )

    def _strptime(self, fmt: str) -> None:
        for k in range(self.start.size):
            text = self.table.text(int(self.start[k]), int(self.end[k]))
            try:
                value = datetime.strptime(text, fmt)
            except ValueError:
                raise self.bad(k, "not a date-time in the given time_format") from None
            self._put(k, value)

    def _put(self, k: int, value: datetime) -> None:
        if value.tzinfo is not None:
            self.seconds[k], self.utc[k] = value.timestamp(), True
        else:
            self.seconds[k] = (value - _EPOCH).total_seconds()

    def _by_shape(self) -> None:
        for a in range(0, self.start.size, CHUNK_ROWS):  # bounded memory for any file
            self._chunk(a, min(a + CHUNK_ROWS, self.start.size))
        for k in np.flatnonzero(np.isnan(self.seconds)):
            self._one(int(k))

    def _chunk(self, a: int, b: int) -> None:
        """Rows [a, b): grouped by the shape of their cell, each shape converted at once."""
        length = self.end[a:b] - self.start[a:b]
        width = min(int(length.max(initial=0)), 48)
        mat = matrix(self.table.buf, self.start[a:b], self.end[a:b], width)
        shape = np.where((mat >= 48) & (mat <= 57), _DIGIT_MARK, mat)
        todo = np.flatnonzero(length <= 48)
        for _ in range(MAX_SHAPES):
            if todo.size == 0:
                break
            example = int(todo[0])
            every = todo.size == length.size
            rows = shape if every else shape[:, todo]
            same = todo[(rows == shape[:, example : example + 1]).all(axis=0)]
            del rows
            whole = same.size == length.size
            self._shape(mat if whole else mat[:, same], same + a, example + a)
            left = np.ones(length.size, dtype=bool)
            left[same] = False
            todo = todo[left[todo]]

    def _shape(self, mat: np.ndarray, rows: np.ndarray, example: int) -> None:
        text = self.table.text(int(self.start[example]), int(self.end[example]))
        for pattern in _FORMATS:
            m = pattern.match(text)
            if m is None:
                continue
            if "e" in pattern.groupindex:
                self.seconds[rows] = _field(mat, m.span("e"), signed=True, decimal=True)
                self.utc[rows] = True
                self.numeric = True
                return
            self._calendar(mat, rows, m)
            return

    def _calendar(self, mat: np.ndarray, rows: np.ndarray, m: re.Match) -> None:
        f = {k: _field(mat, m.span(k)) for k in ("Y", "m", "d", "H", "M")}
        sec = _field(mat, m.span("S")) if m.group("S") else np.zeros(rows.size)
        wrong = (f["m"] < 1) | (f["m"] > 12) | (f["H"] > 23) | (f["M"] > 59) | (sec > 59)
        f["d_ok"] = (f["d"] >= 1) & (f["d"] <= _days_in_month(f["Y"], f["m"]))
        wrong |= ~f["d_ok"]
        if wrong.any():
            raise self.bad(int(rows[np.argmax(wrong)]), "not a date-time")
        s = _days_from_civil(f["Y"], f["m"], f["d"]) * 86400.0
        s += f["H"] * 3600.0 + f["M"] * 60.0 + sec
        if m.group("f"):
            a, b = m.span("f")
            s += _field(mat, (a, b)) / 10.0 ** (b - a)
        if m.groupdict().get("oh"):
            sign = -1.0 if m.group("oh").startswith("-") else 1.0
            a, b = m.span("oh")
            s -= sign * (_field(mat, (a + 1, b)) * 3600.0 + _field(mat, m.span("om")) * 60.0)
            self.utc[rows] = True
        elif m.groupdict().get("Z"):
            self.utc[rows] = True
        self.seconds[rows] = s

    def _one(self, k: int) -> None:
        """A cell no shape matched: the error it deserves (or its value, if Python reads it)."""
        text = self.table.text(int(self.start[k]), int(self.end[k]))
        try:
            self._put(k, datetime.fromisoformat(text))
        except ValueError:
            raise self.bad(
                k, "not a date-time (ISO 8601, dd.mm.yyyy HH:MM[:SS]) or epoch seconds"
            ) from None


def _field(mat: np.ndarray, span: tuple[int, int], *, signed=False, decimal=False) -> np.ndarray:
    """The number in byte positions [a, b) of cells of one shape: the digits sit where the
    first cell (the shape's example) has them, its other bytes (a sign, a point) are the same
    in every cell."""
    a, b = span
    example = mat[:, 0] if mat.shape[1] else np.zeros(mat.shape[0], dtype=np.uint8)
    value = np.zeros(mat.shape[1], dtype=np.int64)
    frac, after_point = 0, False
    for j in range(a, b):
        if 48 <= example[j] <= 57:
            value *= 10
            value += mat[j]
            value -= 48
            frac += int(decimal and after_point)
        elif example[j] == ord("."):
            after_point = True
    out = value / 10.0**frac
    if signed and a < b and example[a] == ord("-"):
        out = -out
    return out


def _days_in_month(y: np.ndarray, m: np.ndarray) -> np.ndarray:
    leap = ((y % 4 == 0) & (y % 100 != 0)) | (y % 400 == 0)
    days = np.array([31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31])[
        np.clip(m, 1, 12).astype(int) - 1
    ]
    return days + ((m == 2) & leap)


def _days_from_civil(y: np.ndarray, m: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Days since 1970-01-01 of a proleptic Gregorian date (vectorised)."""
    y = y.astype(np.int64) - (m <= 2)
    era = np.floor_divide(y, 400)
    yoe = y - era * 400
    mp = (m.astype(np.int64) + 9) % 12
    doy = (153 * mp + 2) // 5 + d.astype(np.int64) - 1
    doe = yoe * 365 + yoe // 4 - yoe // 100 + doy
    return (era * 146097 + doe - 719468).astype(float)


# --------------------------------------------------------------------------- local time


class LocalClock:
    """Local wall-clock seconds -> UTC in one zone, with the rows of a DST change placed by the
    order of the log; ``skipped`` and ``repeated`` hold the lines reported in the notes."""

    def __init__(self, zone: ZoneInfo | None, zone_name: str | None):
        self.zone, self.zone_name = zone, zone_name
        self.skipped: list[int] = []
        self.repeated: list[int] = []

    def to_utc(self, stamps: Stamps, previous: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(t, keep) of every row: UTC seconds and False where the local time does not exist.
        previous[k]: the row before row k in the log's order (-1 for none)."""
        t = stamps.seconds.copy()
        keep = np.ones(t.size, dtype=bool)
        local = np.flatnonzero(~stamps.utc)
        if local.size == 0:
            return t, keep
        if self.zone is None:
            raise stamps.bad(
                int(local[0]), "a local time without an offset; give the trend's time zone"
            )
        naive = stamps.seconds[local]
        hours, inverse = np.unique(np.floor(naive / 3600.0), return_inverse=True)
        offsets = np.array([self._hour_offset(h) for h in hours])
        t[local] = naive - np.nan_to_num(offsets[inverse])
        special = local[np.isnan(offsets[inverse])]
        self._place(stamps, special, previous, t, keep)
        return t, keep

    def _offset(self, naive: datetime, fold: int) -> float:
        return naive.replace(tzinfo=self.zone, fold=fold).utcoffset().total_seconds()

    def _hour_offset(self, hour: float) -> float:
        """The zone's offset (s) through one hour of local time, NaN if it changes in it."""
        a = _EPOCH + timedelta(hours=float(hour))
        b = a + timedelta(seconds=3599)
        found = {self._offset(x, fold) for x in (a, b) for fold in (0, 1)}
        return found.pop() if len(found) == 1 else math.nan

    def _place(self, stamps, rows, previous, t, keep) -> None:
        kinds: dict[int, str] = {}
        for k in rows.tolist():
            naive = _EPOCH + timedelta(seconds=float(stamps.seconds[k]))
            p = int(previous[k])
            second = kinds.get(p) == "second"
            before = None if p < 0 else stamps.seconds[p]
            value, kind = self._local(naive, before, second, float(stamps.seconds[k]))
            kinds[k] = kind
            line = int(stamps.table.lines[k])
            if kind == "skipped":
                keep[k] = False
                self.skipped.append(line)
            else:
                t[k] = value
                if kind != "plain":
                    self.repeated.append(line)

    def _local(self, naive: datetime, before, second: bool, seconds: float):
        first = naive.replace(tzinfo=self.zone, fold=0)
        later = naive.replace(tzinfo=self.zone, fold=1)
        back = first.astimezone(UTC).astimezone(self.zone).replace(tzinfo=None)
        if back != naive:
            return math.nan, "skipped"
        if first.utcoffset() == later.utcoffset():
            return first.timestamp(), "plain"
        if second or (before is not None and seconds < before):
            return later.timestamp(), "second"
        return first.timestamp(), "first"

    def notes(self) -> list[str]:
        out = []
        if self.skipped:
            lines = sorted(self.skipped)
            out.append(
                f"{len(lines)} row(s) at local times that do not exist in {self.zone_name} "
                f"(the hour skipped when daylight saving time starts) were left out: lines "
                f"{lines[0]}-{lines[-1]}"
            )
        if self.repeated:
            out.append(
                f"{len(self.repeated)} row(s) fall in the hour {self.zone_name} repeats when "
                "daylight saving time ends; they were placed by the order of the log"
            )
        return out
