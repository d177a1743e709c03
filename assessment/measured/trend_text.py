"""The text of a trend CSV as a table of cells, scanned with numpy over the whole file.

The bytes are decoded once (UTF-8 or cp1252, with or without a byte order mark; UTF-16 with a
byte order mark, or without one when every other byte is NUL) and kept as one uint8 array; the
separators and line ends are found in one pass, and a cell is a (start, end) slice of that
array. Nothing is held per cell as a Python object: a column becomes a fixed-width byte matrix
only while it is parsed (:mod:`assessment.measured.trend_numbers`, :mod:`assessment.measured.trend_clock`).

The separator is the one of ``;``, tab and ``,`` that splits the most lines of the file into
the header's number of fields. Quoted cells (``"21,5"``) are read as the csv module reads them.
"""

from __future__ import annotations

import codecs
import csv
import io
from dataclasses import dataclass

import numpy as np

from assessment.errors import LoopcheckError

_SEPARATORS = (";", "\t", ",")
_SPACE = np.zeros(256, dtype=bool)
_SPACE[[ord(c) for c in ' \t\r"']] = True
_CHUNK = 1 << 23
_UNIT_SEPARATOR = "\x1f"  # what a quoted file is re-joined with: it never occurs in a trend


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
class Table:
    """The scanned file. buf: its text as bytes ending in a newline; encoding: how names are
    decoded; separator; header: the cells of the first line; rows: index (into the line
    arrays) of each data line; line_first: index into ``delims`` of each line's first field;
    n_fields: fields per line; delims: position in buf of the end of every field."""

    name: str
    buf: np.ndarray
    encoding: str
    separator: str
    header: list[str]
    rows: np.ndarray
    line_first: np.ndarray
    n_fields: np.ndarray
    delims: np.ndarray
    quoted_separator: str | None = None  # the file's separator when its cells were quoted

    def __post_init__(self) -> None:
        #: the 1-based line number of each data row (the header is line 1)
        self.lines = self.rows + 1

    def bounds(self, column: int, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(start, end) in buf of the cell of ``column`` in each data row (or in ``rows``,
        indices into the data rows), stripped of spaces, carriage returns and quotes; a row
        without that cell gives an empty one."""
        lines = self.rows if rows is None else self.rows[rows]
        has = column < self.n_fields[lines]
        idx = np.where(has, self.line_first[lines] + column, 0)
        end = np.where(has, self.delims[idx], 0).astype(np.int64)
        prev = np.maximum(idx - 1, 0)
        start = np.where(has & (idx > 0), self.delims[prev] + 1, 0).astype(np.int64)
        start = np.where(has, start, 0)
        return _strip(self.buf, start, end)

    def text(self, start: int, end: int) -> str:
        """One cell as text."""
        return bytes(self.buf[start:end]).decode(self.encoding, errors="replace")


def _strip(buf: np.ndarray, start: np.ndarray, end: np.ndarray):
    while True:
        more = (start < end) & _SPACE[buf[np.minimum(start, buf.size - 1)]]
        if not more.any():
            break
        start = start + more
    while True:
        more = (end > start) & _SPACE[buf[np.maximum(end - 1, 0)]]
        if not more.any():
            break
        end = end - more
    return start, end


def matrix(buf: np.ndarray, start: np.ndarray, end: np.ndarray, width: int) -> np.ndarray:
    """The cells as a (width, n) uint8 matrix: row j holds the j-th byte of every cell, zero
    past a cell's end (cells longer than width are cut)."""
    length = end - start
    out = np.empty((width, start.size), dtype=np.uint8)
    at = np.minimum(start, buf.size - 1)
    top = buf.size - 1
    for j in range(width):
        np.take(buf, at, out=out[j])
        out[j] *= j < length
        np.minimum(at + 1, top, out=at)
    return out


def _counts(buf: np.ndarray, chars: str) -> dict[str, int]:
    """How often each of ``chars`` occurs in buf (a chunk at a time)."""
    out = dict.fromkeys(chars, 0)
    for a in range(0, buf.size, _CHUNK):
        sub = buf[a : a + _CHUNK]
        for c in chars:
            out[c] += int(np.count_nonzero(sub == ord(c)))
    return out


def positions(buf: np.ndarray, *values: int) -> np.ndarray:
    """Positions (int32) of the bytes equal to any of ``values``, found a chunk at a time so
    that no mask of the whole file is held."""
    out = []
    for a in range(0, buf.size, _CHUNK):
        sub = buf[a : a + _CHUNK]
        mask = sub == values[0]
        for v in values[1:]:
            mask |= sub == v
        out.append((np.flatnonzero(mask) + a).astype(np.int32))
    return np.concatenate(out) if out else np.empty(0, dtype=np.int32)


# --------------------------------------------------------------------------- decoding


def decode(raw: bytes) -> tuple[bytes, int, str]:
    """(text as bytes in an ASCII-compatible encoding, bytes to skip at its start (a byte
    order mark), that encoding)."""
    if raw.startswith(codecs.BOM_UTF8):
        return raw, len(codecs.BOM_UTF8), "utf-8"
    for bom, name in (
        (codecs.BOM_UTF16_LE, "utf-16-le"),
        (codecs.BOM_UTF16_BE, "utf-16"),
    ):
        if raw.startswith(bom):
            return raw.decode(name, errors="replace").lstrip("\ufeff").encode("utf-8"), 0, "utf-8"
    head = raw[:4096]
    half = len(head) // 2
    if half >= 2 and head[1::2].count(0) > 0.9 * half:
        return raw.decode("utf-16-le", errors="replace").encode("utf-8"), 0, "utf-8"
    if half >= 2 and head[0::2].count(0) > 0.9 * half:
        return raw.decode("utf-16-be", errors="replace").encode("utf-8"), 0, "utf-8"
    if raw.isascii():
        return raw, 0, "ascii"
    # Only the stretch from the first to the last byte above 127 can be invalid UTF-8 (often
    # just the header's degree signs): decode that, not the whole file.
    first, last = _high_span(np.frombuffer(raw, dtype=np.uint8))
    try:
        raw[first : last + 1].decode("utf-8")
    except UnicodeDecodeError:
        return raw, 0, "cp1252"
    return raw, 0, "utf-8"


def _high_span(buf: np.ndarray) -> tuple[int, int]:
    """The first and last position of a byte above 127 (the file is not ASCII)."""
    first = last = -1
    for a in range(0, buf.size, _CHUNK):
        at = np.flatnonzero(buf[a : a + _CHUNK] >= 128)
        if at.size:
            first = a + int(at[0]) if first < 0 else first
            last = a + int(at[-1])
    return first, last


def _lines_of(buf: np.ndarray) -> np.ndarray:
    """Positions of the line ends (LF; a file of CR line ends is read too)."""
    return positions(buf, 10)


# --------------------------------------------------------------------------- scanning


def scan(raw: bytes, *, name: str, separator: str | None, max_line: int) -> Table:
    """The table of a file's bytes (TrendError naming ``name`` and the line when a line is
    too long or the file is empty)."""
    data, skip, encoding = decode(raw)
    del raw
    if b"\n" not in data and b"\r" in data:
        data, skip = data[skip:].replace(b"\r", b"\n"), 0
    buf = np.frombuffer(data, dtype=np.uint8, offset=skip)
    if buf.size == 0 or buf[-1] != 10:
        buf = np.concatenate([buf, np.array([10], dtype=np.uint8)])
    del data
    nl = _lines_of(buf)
    _check_lengths(nl, name=name, max_line=max_line)
    counts = _counts(buf, '";\t,')
    sep = separator or detect_separator(buf, nl, counts)
    quoted = None
    if counts['"']:
        buf, nl = _unquoted(buf.tobytes(), encoding, sep)
        sep, quoted = _UNIT_SEPARATOR, sep
    delims = positions(buf, 10, ord(sep))
    is_nl = buf[delims] == 10
    ends = np.flatnonzero(is_nl).astype(np.int32)
    line_first = np.concatenate([[0], ends[:-1] + 1]).astype(np.int32)
    n_fields = (ends - line_first + 1).astype(np.int32)
    start = np.concatenate([[0], delims[ends[:-1]] + 1]).astype(np.int64)
    blank = (n_fields == 1) & _blank(buf, start, delims[ends].astype(np.int64))
    filled = np.flatnonzero(~blank)
    if filled.size == 0:
        raise TrendError(f"{name}: the file is empty", code="trend_empty", line=1)
    head = int(filled[0])
    table = Table(name, buf, encoding, sep, [], filled[1:], line_first, n_fields, delims, quoted)
    table.header = _header_cells(table, head)
    return table


def _blank(buf, start, end) -> np.ndarray:
    s, e = _strip(buf, start, end)
    return s >= e


def _header_cells(table: Table, line: int) -> list[str]:
    first = int(table.line_first[line])
    out, begin = [], 0 if line == 0 else int(table.delims[first - 1]) + 1
    for k in range(first, first + int(table.n_fields[line])):
        end = int(table.delims[k])
        out.append(table.text(begin, end).strip().strip('"').strip())
        begin = end + 1
    return out


def _check_lengths(nl: np.ndarray, *, name: str, max_line: int) -> None:
    lengths = np.diff(np.concatenate([[-1], nl])) - 1
    over = np.flatnonzero(lengths > max_line)
    if over.size:
        k = int(over[0])
        raise TrendError(
            f"{name}: line {k + 1} has {int(lengths[k])} characters, more than the limit "
            f"of {max_line}",
            code="trend_line_too_long",
            line=k + 1,
        )


def detect_separator(buf: np.ndarray, nl: np.ndarray, counts: dict[str, int]) -> str:
    """The separator that gives most lines the header's number of fields (ties: the one
    occurring most often in the header)."""
    best, score = ",", (-1, -1)
    starts = np.concatenate([[0], nl[:-1] + 1])
    head = buf[: int(nl[0]) + 1] if nl.size else buf
    # A separator the header lacks splits no line alike; one alone in the header is the one.
    candidates = [sep for sep in _SEPARATORS if counts[sep] and (head == ord(sep)).any()]
    if len(candidates) == 1:
        return candidates[0]
    for sep in candidates:
        at = positions(buf, ord(sep))
        per_line = np.searchsorted(at, nl) - np.searchsorted(at, starts)
        header = int(per_line[0])
        if header == 0:
            continue
        same = int(np.count_nonzero(per_line[1:] == header))
        if (same, header) > score:
            best, score = sep, (same, header)
    return best


def _unquoted(data: bytes, encoding: str, sep: str) -> tuple[np.ndarray, np.ndarray]:
    """A quoted file re-joined without quotes by a separator no cell holds."""
    text = data.decode(encoding, errors="replace")
    out = io.StringIO()
    for row in csv.reader(io.StringIO(text, newline=""), delimiter=sep):
        out.write(_UNIT_SEPARATOR.join(c.replace(_UNIT_SEPARATOR, " ") for c in row))
        out.write("\n")
    joined = out.getvalue().encode(encoding, errors="replace")
    buf = np.frombuffer(joined, dtype=np.uint8)
    return buf, _lines_of(buf)
