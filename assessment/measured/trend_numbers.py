"""Numbers of a trend's cells, parsed a column at a time with numpy, and the decimal mark.

A cell is a number with an optional sign, digits and at most one decimal mark; a number with
thousands grouping (``7.500`` or ``7.500,0`` where the decimal mark is a comma, ``7,500.0``
where it is a point) is read as grouped (7500) and counted, so the import notes can say so. A
cell of another form is read by Python's ``float`` (exponents, ``nan``), or as a switch
(``on``/``off``, ``ein``/``aus``, ``true``/``false``); empty and missing cells (``nan``,
``null``, ``n/a``) hold no value.

The decimal mark is decided over every cell of the columns read (:func:`detect_decimal`): a
mark followed by other than three digits is a decimal mark; a number holding both marks has
its decimal mark last; when every marked number of the file could be either (``7.500``,
``21,125``) the file is refused with the line of one and a remedy (give the decimal mark).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from assessment.measured.trend_text import Table, TrendError, matrix

MAX_WIDTH = 40  # cells longer than this are read one by one
_MISSING = {"", "nan", "null", "na", "n/a", "none", "-", "--"}
_BOOLEAN = {"on": 1.0, "off": 0.0, "true": 1.0, "false": 0.0, "ein": 1.0, "aus": 0.0}
_POW10 = 10.0 ** np.arange(0, 23)
_COMMA, _POINT, _MINUS, _PLUS = ord(","), ord("."), ord("-"), ord("+")


@dataclass
class Evidence:
    """What the cells say about the decimal mark: per mark, how many cells use it as a
    decimal mark for sure (and the first such row), and how many could be grouping."""

    sure: dict[str, int] = field(default_factory=lambda: {",": 0, ".": 0})
    first: dict[str, int | None] = field(default_factory=lambda: {",": None, ".": None})
    either: int = 0
    either_first: int | None = None
    either_column: int | None = None
    first_column: dict[str, int | None] = field(default_factory=lambda: {",": None, ".": None})

    def add(self, mark: str, rows: np.ndarray, lines: np.ndarray, column: int) -> None:
        if rows.size == 0:
            return
        self.sure[mark] += int(rows.size)
        line = int(lines[rows[0]])
        if self.first[mark] is None or line < self.first[mark]:
            self.first[mark], self.first_column[mark] = line, column

    def add_either(self, rows: np.ndarray, lines: np.ndarray, column: int) -> None:
        if rows.size == 0:
            return
        self.either += int(rows.size)
        line = int(lines[rows[0]])
        if self.either_first is None or line < self.either_first:
            self.either_first, self.either_column = line, column


@dataclass
class Marks:
    """Per cell of a column matrix: its length, sign, and where and how many marks it has."""

    length: np.ndarray
    digits: np.ndarray
    signed: np.ndarray
    plain: np.ndarray  # only sign, digits and marks
    n_comma: np.ndarray
    n_point: np.ndarray
    last_comma: np.ndarray
    last_point: np.ndarray


def marks_of(mat: np.ndarray, length: np.ndarray) -> Marks:
    """The marks of a (width, n) cell matrix, a byte position at a time."""
    width, n = mat.shape
    zeros = np.zeros(n, dtype=np.int16)  # a cell has at most MAX_WIDTH bytes
    digits, n_comma, n_point = zeros.copy(), zeros.copy(), zeros.copy()
    last_comma, last_point = zeros - 1, zeros - 1
    other = np.zeros(n, dtype=bool)
    signed = (mat[0] == _MINUS) | (mat[0] == _PLUS) if width else np.zeros(n, dtype=bool)
    for j in range(width):
        row = mat[j]
        digit = (row >= 48) & (row <= 57)
        comma, point = row == _COMMA, row == _POINT
        digits += digit
        n_comma += comma
        n_point += point
        last_comma[comma] = j
        last_point[point] = j
        odd = ~(digit | comma | point | (row == 0))
        if j == 0:
            odd &= ~signed
        other |= odd
    return Marks(
        length=length,
        digits=digits,
        signed=signed,
        plain=~other & (length <= width),
        n_comma=n_comma,
        n_point=n_point,
        last_comma=last_comma,
        last_point=last_point,
    )


def _grouping_shaped(m: Marks, last: np.ndarray) -> np.ndarray:
    """Cells with one mark, three digits after it and one to three before (no leading 0)."""
    before = last - m.signed
    return (m.length - last - 1 == 3) & (before >= 1) & (before <= 3)


def collect(evidence: Evidence, mat: np.ndarray, m: Marks, lines: np.ndarray, column: int):
    """Add a column's cells to the evidence on the decimal mark."""
    ok = m.plain & (m.digits > 0)
    only_c = ok & (m.n_comma == 1) & (m.n_point == 0)
    only_p = ok & (m.n_point == 1) & (m.n_comma == 0)
    if mat.shape[0] > 1:
        zero = np.where(m.signed, mat[1], mat[0]) == ord("0")
    else:
        zero = np.zeros(mat.shape[1], bool)
    group_c = only_c & _grouping_shaped(m, m.last_comma) & ~zero
    group_p = only_p & _grouping_shaped(m, m.last_point) & ~zero
    both = ok & (m.n_comma > 0) & (m.n_point > 0)
    comma_last = both & (m.last_comma > m.last_point)
    evidence.add(
        ",",
        np.flatnonzero((only_c & ~group_c) | comma_last | (ok & (m.n_point > 1))),
        lines,
        column,
    )
    evidence.add(
        ".",
        np.flatnonzero((only_p & ~group_p) | (both & ~comma_last) | (ok & (m.n_comma > 1))),
        lines,
        column,
    )
    evidence.add_either(np.flatnonzero(group_c | group_p), lines, column)


def decide(evidence: Evidence, *, separator: str, name: str) -> str:
    """The decimal mark of the file from its evidence (TrendError when the cells disagree or
    are all ambiguous)."""
    comma, point = evidence.sure[","], evidence.sure["."]
    if comma and point:
        minority = "," if comma < point else "."
        line, column = evidence.first[minority], evidence.first_column[minority]
        other = evidence.first["." if minority == "," else ","]
        raise TrendError(
            f"{name}: line {line}, column {column + 1}: a decimal "
            f"{'comma' if minority == ',' else 'point'} while line {other} uses a decimal "
            f"{'point' if minority == ',' else 'comma'}; give the file's decimal mark",
            code="trend_decimal_ambiguous",
            line=line,
            column=column + 1,
        )
    if comma or point:
        return "," if comma else "."
    if evidence.either and separator != ",":
        line, column = evidence.either_first, evidence.either_column
        raise TrendError(
            f"{name}: line {line}, column {column + 1}: every number with a mark has three "
            "digits after it, so it reads with a decimal mark or with thousands grouping "
            "(7.500 = 7.5 or 7500); give the file's decimal mark",
            code="trend_decimal_ambiguous",
            line=line,
            column=column + 1,
        )
    return "."


@dataclass
class Parsed:
    """A column's values (NaN where a cell holds none), which cells held one, and how many
    were read with thousands grouping (with the first line)."""

    values: np.ndarray
    present: np.ndarray
    grouped: int = 0
    grouped_line: int | None = None
    marked: bool = False  # whether any cell holds a decimal mark or grouping


def guess(evidence: Evidence) -> str | None:
    """The decimal mark the evidence so far is sure of, None while it is not."""
    comma, point = evidence.sure[","], evidence.sure["."]
    if comma and not point:
        return ","
    if point and not comma:
        return "."
    return None


class Columns:
    """Parses the numeric columns of a table in one pass each: while the decimal mark is not
    given, each column is parsed with the mark the evidence so far points to, and the file's
    mark is decided over all of them at the end (:meth:`finish`); the few columns parsed with
    another mark (or whose error may come from it) are named for parsing again."""

    def __init__(self, table: Table, decimal: str | None, rows=None):
        self.table, self.decimal, self.rows = table, decimal, rows
        self.evidence = Evidence()
        self.used: dict[int, tuple[str, bool]] = {}  # column -> (mark used, marked)
        self.failed: set[int] = set()  # columns whose error may come from the mark used
        self.lines = table.lines if rows is None else table.lines[rows]

    def parse(self, column: int, *, label: str, column_id) -> Parsed | None:
        """The column's numbers, or None when it must wait for the file's decimal mark."""
        prepared = column_matrix(self.table, column, self.rows)
        mat, length, _, _ = prepared
        m = marks_of(mat, length)
        if self.decimal is None:
            collect(self.evidence, mat, m, self.lines, column)
        mark = self.decimal or guess(self.evidence) or "."
        try:
            parsed = parse_column(
                self.table,
                column,
                mark,
                label=label,
                rows=self.rows,
                column_id=column_id,
                prepared=(*prepared, m),
            )
        except TrendError:
            if self.decimal is not None:
                raise
            self.used[column] = (mark, True)
            self.failed.add(column)
            return None
        self.used[column] = (mark, parsed.marked)
        return parsed

    def finish(self) -> tuple[str, list[int]]:
        """(the file's decimal mark, the columns to parse again with it)."""
        final = self.decimal or decide(
            self.evidence, separator=self.table.separator, name=self.table.name
        )
        again = [
            c
            for c, (mark, marked) in self.used.items()
            if (marked and mark != final) or c in self.failed
        ]
        return final, again


def column_matrix(table: Table, column: int, rows=None):
    start, end = table.bounds(column, rows)
    length = end - start
    width = int(min(MAX_WIDTH, length.max(initial=0)))
    return matrix(table.buf, start, end, width), length, start, end


def parse_column(
    table: Table,
    column: int,
    decimal: str,
    *,
    label: str,
    rows=None,
    column_id=None,
    prepared=None,
) -> Parsed:
    """The numbers of one column (of the data rows, or of ``rows``). TrendError naming the
    line and ``label`` (how the column is named) for a cell that is not a number. prepared:
    the column's (matrix, length, start, end, marks) when they are at hand."""
    if prepared is None:
        mat, length, start, end = column_matrix(table, column, rows)
        m = marks_of(mat, length)
    else:
        mat, length, start, end, m = prepared
    lines = table.lines if rows is None else table.lines[rows]
    group = "." if decimal == "," else ","
    n_dec = m.n_comma if decimal == "," else m.n_point
    n_group = m.n_point if decimal == "," else m.n_comma
    fast = m.plain & (m.digits > 0) & (m.digits <= 15) & (n_dec <= 1) & (n_group == 0)
    values = np.full(length.size, math.nan)
    values[fast] = _digits_value(mat[:, fast], ord(decimal), m.signed[fast])
    present = fast.copy()
    out = Parsed(values, present, marked=bool((m.n_comma > 0).any() or (m.n_point > 0).any()))
    for k in np.flatnonzero(~fast & (length > 0)):
        text = table.text(int(start[k]), int(end[k]))
        try:
            value, grouped = _number(text, decimal, group)
        except ValueError:
            where = column + 1 if column_id is None else column_id
            raise _not_a_number(
                table.name, int(lines[k]), label, where, text, decimal, group
            ) from None
        if grouped:
            out.grouped += 1
            out.grouped_line = out.grouped_line or int(lines[k])
        if value is not None:
            values[k], present[k] = value, True
    return out


def _not_a_number(name, line, label, column, text, decimal, group) -> TrendError:
    hint = ""
    if group in text:
        hint = (
            f" (a '{group}' that is not a thousands grouping, in a file whose decimal mark is "
            f"'{decimal}'; give the decimal mark if it is another)"
        )
    return TrendError(
        f"{name}: line {line}, {label}: not a number{hint}",
        code="trend_not_numeric",
        line=line,
        column=column,
    )


def _digits_value(mat: np.ndarray, mark: int, signed: np.ndarray) -> np.ndarray:
    """Sign, digits and at most one decimal mark -> the float Python's float() gives."""
    n = mat.shape[1]
    mantissa = np.zeros(n, dtype=np.int64)
    frac = np.zeros(n, dtype=np.int64)
    after = np.zeros(n, dtype=bool)
    for row in mat:
        digit = (row >= 48) & (row <= 57)
        mantissa *= 1 + 9 * digit.astype(np.int64)
        mantissa += digit * (row.astype(np.int64) - 48)
        frac += digit & after
        after |= row == mark
    negative = signed & (mat[0] == _MINUS) if mat.shape[0] else signed
    value = mantissa.astype(float) / _POW10[np.minimum(frac, 22)]
    return np.where(negative, -value, value)


def _grouped_pattern(group: str, decimal: str) -> re.Pattern:
    g, d = re.escape(group), re.escape(decimal)
    return re.compile(rf"^[+-]?[1-9]\d{{0,2}}(?:{g}\d{{3}})+(?:{d}\d+)?$")


_PATTERNS = {(",", "."): _grouped_pattern(".", ","), (".", ","): _grouped_pattern(",", ".")}


def _number(text: str, decimal: str, group: str) -> tuple[float | None, bool]:
    """(value or None for a missing cell, whether it was read with thousands grouping);
    ValueError when the cell is not a number."""
    low = text.strip().lower()
    if low in _MISSING:
        return None, False
    if low in _BOOLEAN:
        return _BOOLEAN[low], False
    grouped = False
    if group in low:
        if not _PATTERNS[(decimal, group)].match(low):
            raise ValueError(low)
        low, grouped = low.replace(group, ""), True
    if decimal == ",":
        low = low.replace(",", ".")
    value = float(low)
    return (value if math.isfinite(value) else None), grouped
