"""The two layouts of a trend CSV read into points: time stamps (UTC s), values, units, notes.

The file is scanned once (:mod:`assessment.measured.trend_text`), each row's time stamp parsed once
(:mod:`assessment.measured.trend_clock`) and each column of values at once
(:mod:`assessment.measured.trend_numbers`). Time must run forward: a row whose time is before the one
logged before it (a clock set back) and two rows with the same time stamp (of one point, in a
long file) are refused with their lines, unless ``order="sort"`` (the rows are sorted by time)
or ``duplicates="mean"`` (the values at one stamp are averaged); either says so in the notes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from assessment.measured.trend_clock import LocalClock, Stamps, zone_of
from assessment.measured.trend_numbers import (
    Columns,
    Evidence,
    collect,
    column_matrix,
    decide,
    marks_of,
    parse_column,
)
from assessment.measured.trend_text import Table, TrendError, matrix
from assessment.measured.units import UnitError, converter

TIME_NAMES = (
    "time", "timestamp", "time stamp", "date", "datetime", "date/time", "date time", "zeit",
    "zeitstempel", "datum", "datum/uhrzeit", "datum uhrzeit", "uhrzeit", "zeitpunkt",
)  # fmt: skip
POINT_NAMES = (
    "point", "name", "datapoint", "data point", "point name", "tag", "signal", "sensor",
    "object", "datenpunkt", "datenpunktname", "bezeichnung", "messpunkt", "objekt",
)  # fmt: skip
VALUE_NAMES = ("value", "wert", "messwert", "val", "reading")
UNIT_NAMES = ("unit", "units", "einheit", "maßeinheit", "engineering unit")
ORDERS = ("refuse", "sort")
DUPLICATES = ("refuse", "mean")
MAX_NAME = 128  # characters of a point's name in a long file
_HEADER_UNIT = re.compile(r"^(.*?)\s*[\[(]\s*([^\[\]()]+?)\s*[\])]\s*$")


@dataclass
class Read:
    """What a file holds: point -> (t, v) in the file's units, point -> unit in the file."""

    points: dict[str, tuple[np.ndarray, np.ndarray]]
    sources: dict[str, str | None]
    row_times: np.ndarray
    notes: list[str] = field(default_factory=list)
    found: dict = field(default_factory=dict)


def found_of(table: Table, layout: str, decimal: str, time_column: str, stamps: Stamps) -> dict:
    """How the file was read: layout, separator, decimal mark, encoding, time column and
    the kind of its time stamps."""
    return {
        "layout": layout,
        "separator": table.separator if table.separator != "\x1f" else table.quoted_separator,
        "decimal": decimal,
        "encoding": table.encoding,
        "time_column": time_column,
        "time_format": stamps.kind(),
    }


def header(cells: list[str]) -> tuple[list[str], dict[str, str]]:
    """The names of the header's cells and the units they carry (``name [unit]``)."""
    names, found = [], {}
    for cell in cells:
        text = cell.strip()
        m = _HEADER_UNIT.match(text)
        if m and m.group(1):
            text = m.group(1).strip()
            found[text] = m.group(2)
        names.append(text)
    return names, found


def _first(lower: list[str], candidates) -> int | None:
    return next((lower.index(c) for c in candidates if c in lower), None)


def long_columns(names: list[str]) -> tuple[int, int, int | None] | None:
    """(point, value, unit) column indices of a long layout's header, None if it is wide."""
    lower = [n.lower() for n in names]
    p, v = _first(lower, POINT_NAMES), _first(lower, VALUE_NAMES)
    if p is None or v is None:
        return None
    return p, v, _first(lower, UNIT_NAMES)


def time_index(table: Table, names: list[str], time_column: str | None) -> int:
    if time_column is not None:
        if time_column not in names:
            raise TrendError(
                f"{table.name}: no time column '{time_column}' in the header",
                code="trend_no_time_column",
                line=1,
                column=time_column,
            )
        return names.index(time_column)
    lower = [n.lower() for n in names]
    found = _first(lower, TIME_NAMES)
    return 0 if found is None else found


def stamps_of(table: Table, index: int, names, time_column, time_format) -> Stamps:
    named = time_column is not None or names[index].lower() in TIME_NAMES
    try:
        return Stamps(table, index, time_format=time_format)
    except TrendError as exc:
        if named or exc.line != int(table.lines[0]):
            raise
        raise TrendError(
            f"{table.name}: no time column: no header reads {', '.join(TIME_NAMES)}, and "
            f"column {index + 1} holds no time at line {exc.line}; name the time column",
            code="trend_no_time_column",
            line=exc.line,
        ) from None


def detect_decimal(table: Table, columns: list[int], rows=None) -> str:
    """The decimal mark, from every cell of ``columns`` (see :mod:`assessment.measured.trend_numbers`)."""
    evidence = Evidence()
    lines = table.lines if rows is None else table.lines[rows]
    for c in columns:
        mat, length, _, _ = column_matrix(table, c, rows)
        collect(evidence, mat, marks_of(mat, length), lines, c)
    return decide(evidence, separator=table.separator, name=table.name)


def grouping_note(count: int, line: int | None, decimal: str) -> str:
    group = "." if decimal == "," else ","
    return (
        f"{count} number(s) with thousands grouping '{group}' (the first at line {line}) were "
        f"read as grouped, the decimal mark being '{decimal}' (7{group}500 = 7500)"
    )


# --------------------------------------------------------------------------- time order


class Order:
    """Checks that time runs forward over rows given in the log's order; sorts or averages
    when the options say so, and keeps what it did for the notes."""

    def __init__(self, table: Table, *, order: str, duplicates: str):
        if order not in ORDERS:
            raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
        if duplicates not in DUPLICATES:
            raise ValueError(f"duplicates must be one of {DUPLICATES}, got {duplicates!r}")
        self.table, self.order, self.duplicates = table, order, duplicates
        self.sorted_rows, self.sorted_line = 0, None
        self.duplicated, self.duplicated_line = 0, None

    def arrange(self, rows: np.ndarray, t: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
        """(rows, group): the rows in time order and, per row, the index of its time stamp
        (rows sharing one stamp share it). rows: indices of data rows in the log's order."""
        tr = t[rows]
        back = np.flatnonzero(np.diff(tr) < 0)
        if back.size:
            rows, tr = self._sort(rows, tr, back, what)
        same = np.flatnonzero(np.diff(tr) == 0)
        if same.size:
            self._duplicates(rows, same, what)
        group = np.concatenate([[0], np.cumsum(np.diff(tr) != 0)]) if tr.size else tr.astype(int)
        return rows, group.astype(np.int64)

    def _sort(self, rows, tr, back, what):
        lines = self.table.lines
        k = int(back[0])
        line, before = int(lines[rows[k + 1]]), int(lines[rows[k]])
        if self.order == "refuse":
            raise TrendError(
                f"{self.table.name}: line {line}{what}: its time is {tr[k] - tr[k + 1]:g} s "
                f"before that of line {before} (the log's clock went back?); correct the log, "
                "or read it with its rows sorted by time (time order 'sort')",
                code="trend_time_order",
                line=line,
                column="time",
            )
        self.sorted_rows += int(back.size)
        self.sorted_line = min(self.sorted_line or line, line)
        perm = np.argsort(tr, kind="stable")
        return rows[perm], tr[perm]

    def _duplicates(self, rows, same, what):
        lines = self.table.lines
        a, b = int(lines[rows[same[0]]]), int(lines[rows[same[0] + 1]])
        if self.duplicates == "refuse":
            raise TrendError(
                f"{self.table.name}: lines {a} and {b}{what} have the same time stamp; remove "
                "one, or read the file with the values at one stamp averaged (duplicates "
                "'mean')",
                code="trend_duplicate_time",
                line=b,
                column="time",
            )
        self.duplicated += int(same.size)
        self.duplicated_line = min(self.duplicated_line or a, a)

    def notes(self) -> list[str]:
        out = []
        if self.sorted_rows:
            out.append(
                f"{self.sorted_rows} row(s) ran back in time (the first at line "
                f"{self.sorted_line}); the rows were sorted by time as asked"
            )
        if self.duplicated:
            out.append(
                f"{self.duplicated} row(s) repeat the time stamp of the row before (the first "
                f"at line {self.duplicated_line}); the values at one stamp were averaged as asked"
            )
        return out


def _collapse(t: np.ndarray, v: np.ndarray, group: np.ndarray):
    """Values sharing a stamp (same group) averaged; t, v, group in time order."""
    if group.size == 0 or np.all(np.diff(group) != 0):
        return t, v
    counts = np.bincount(group)
    have = counts > 0
    sums = np.bincount(group, weights=v)
    first = np.flatnonzero(np.concatenate([[True], np.diff(group) != 0]))
    return t[first], (sums[have] / counts[have])


# --------------------------------------------------------------------------- layouts


@dataclass
class Options:
    name: str
    timezone: str | None
    time_column: str | None
    time_format: str | None
    decimal: str | None
    order: str
    duplicates: str


def read_wide(table: Table, names, header_units, wanted, named, o: Options) -> Read:
    t_index = time_index(table, names, o.time_column)
    keep = _wide_columns(table, names, t_index, wanted)
    stamps = stamps_of(table, t_index, names, o.time_column, o.time_format)
    clock = LocalClock(zone_of(o.timezone), o.timezone)
    n = stamps.seconds.size
    t, alive = clock.to_utc(stamps, np.arange(n) - 1)
    order = Order(table, order=o.order, duplicates=o.duplicates)
    rows, group = order.arrange(np.flatnonzero(alive), t, "")
    points, notes, grouped_by = {}, [], {}
    t_rows = t[rows]
    columns = Columns(table, o.decimal)

    def put(c: int, parsed) -> None:
        present = parsed.present[rows]
        if present.all():  # one array of times for every point logged on every row
            tp, vp, gp = t_rows, parsed.values[rows], group
        else:
            tp, vp, gp = t_rows[present], parsed.values[rows][present], group[present]
        points[names[c]] = _collapse(tp, vp, gp)
        grouped_by[c] = SimpleNamespace(grouped=parsed.grouped, grouped_line=parsed.grouped_line)

    def how(c: int) -> dict:
        label = f"column '{names[c]}'" if names[c] in named else f"column {c + 1}"
        return {"label": label, "column_id": names[c] if names[c] in named else c + 1}

    for c in keep:
        parsed = columns.parse(c, **how(c))
        if parsed is not None:
            put(c, parsed)
        del parsed
    decimal, again = columns.finish()
    for c in again:
        put(c, parse_column(table, c, decimal, **how(c)))
    points = {names[c]: points[names[c]] for c in keep}
    grouped = (0, None)
    for parsed in grouped_by.values():
        grouped = _more(grouped, parsed)
    if grouped[0]:
        notes.append(grouping_note(grouped[0], grouped[1], decimal))
    row_times = t_rows if np.all(np.diff(group) != 0) else np.unique(t_rows)
    sources = {names[c]: header_units.get(names[c]) for c in keep}
    found = found_of(table, "wide", decimal, names[t_index], stamps)
    return Read(points, sources, row_times, clock.notes() + order.notes() + notes, found)


def _more(grouped: tuple, parsed) -> tuple:
    if not parsed.grouped:
        return grouped
    lines = [x for x in (grouped[1], parsed.grouped_line) if x is not None]
    return grouped[0] + parsed.grouped, min(lines)


def _wide_columns(table: Table, names, t_index: int, wanted) -> list[int]:
    if wanted is None:
        return [i for i in range(len(names)) if i != t_index and names[i]]
    missing = [p for p in wanted if p not in names]
    if missing:
        raise TrendError(
            f"{table.name}: no column '{missing[0]}' in the header",
            code="trend_unknown_column",
            line=1,
            column=missing[0],
        )
    return [names.index(p) for p in wanted]


def _strings(table: Table, column: int) -> tuple[list[str], np.ndarray]:
    """(distinct texts, index of each data row's text) of a column of names."""
    start, end = table.bounds(column)
    too_long = np.flatnonzero(end - start > MAX_NAME)
    if too_long.size:
        line = int(table.lines[too_long[0]])
        raise TrendError(
            f"{table.name}: line {line}, column {column + 1}: a name longer than {MAX_NAME} "
            "characters",
            code="trend_line_too_long",
            line=line,
            column=column + 1,
        )
    width = max(1, int((end - start).max(initial=1)))
    mat = np.ascontiguousarray(matrix(table.buf, start, end, width).T)
    distinct, inverse = np.unique(mat.view(f"S{width}").ravel(), return_inverse=True)
    texts = [d.decode(table.encoding, errors="replace").strip() for d in distinct]
    return texts, inverse.ravel()


def read_long(table: Table, names, columns, wanted, named, o: Options) -> Read:
    p_i, v_i, u_i = columns
    t_index = time_index(table, names, o.time_column)
    point_names, pid = _strings(table, p_i)
    index = {n: k for k, n in enumerate(point_names)}
    chosen = [p for p in point_names if p] if wanted is None else list(wanted)
    for p in chosen:
        if p not in index:
            raise TrendError(
                f"{table.name}: no rows of point '{p}'", code="trend_unknown_column", column=p
            )
    mask = np.isin(pid, [index[p] for p in chosen])
    rows_all = np.flatnonzero(mask)
    stamps = stamps_of(table, t_index, names, o.time_column, o.time_format)
    decimal = o.decimal or detect_decimal(table, [v_i], rows_all)
    label = "the value column" if wanted is None else f"column {v_i + 1}"
    parsed = parse_column(table, v_i, decimal, label=label)
    units, uid = _strings(table, u_i) if u_i is not None else ([""], np.zeros(pid.size, int))
    previous = _previous_of_same(pid)
    clock = LocalClock(zone_of(o.timezone), o.timezone)
    t, alive = clock.to_utc(stamps, previous)
    order = Order(table, order=o.order, duplicates=o.duplicates)
    points, sources = {}, {}
    for p in chosen:
        rows = np.flatnonzero((pid == index[p]) & alive)
        what = f" (point '{p}')" if p in named else ""
        rows, group = order.arrange(rows, t, what)
        present = parsed.present[rows]
        values, sources[p] = _point_units(table, p, rows, parsed.values, uid, units, named)
        points[p] = _collapse(t[rows][present], values[present], group[present])
    notes = clock.notes() + order.notes()
    if parsed.grouped:
        notes.append(grouping_note(parsed.grouped, parsed.grouped_line, decimal))
    row_times = np.unique(np.concatenate([pt for pt, _ in points.values()] or [np.empty(0)]))
    found = found_of(table, "long", decimal, names[t_index], stamps)
    return Read(points, sources, row_times, notes, found)


def _previous_of_same(pid: np.ndarray) -> np.ndarray:
    """For each row, the row before it of the same point (-1 for its first)."""
    order = np.argsort(pid, kind="stable")
    prev = np.full(pid.size, -1, dtype=np.int64)
    same = pid[order[1:]] == pid[order[:-1]]
    prev[order[1:][same]] = order[:-1][same]
    return prev


def _point_units(table, point, rows, values, uid, units, named):
    """The point's values in the unit of its first row with one (rows of another unit are
    converted to it) and that unit."""
    values = values[rows]
    have = [int(u) for u in np.unique(uid[rows]) if units[int(u)]]
    if not have:
        return values, None
    first = units[int(next(u for u in uid[rows] if units[int(u)]))]
    out = values.copy()
    for u in have:
        if units[u] == first:
            continue
        sel = uid[rows] == u
        try:
            out[sel] = converter(units[u], first)(values[sel])
        except UnitError as exc:
            line = int(table.lines[rows[np.argmax(sel)]])
            who = f"point '{point}'" if point in named else "a point"
            raise TrendError(
                f"{table.name}: line {line}, {who}: {exc.message}",
                code=exc.code,
                line=line,
                column=point,
            ) from None
    return out, first
