"""A csv series is read within bounds (bytes, rows, line length), from regular files only, and
no message quotes what the file holds."""

from __future__ import annotations

import os

import numpy as np
import pytest

from assessment.doe import signals
from assessment.doe.signals import check_spec, evaluate
from assessment.errors import ConfigError


def issue_of(spec: dict, **kw):
    with pytest.raises(ConfigError) as caught:
        evaluate(spec, np.array([0.0]), default_time=0.0, **kw)
    (issue,) = caught.value.issues
    return issue


def csv_spec(path, **extra) -> dict:
    return {"function": "csv", "file": str(path), "column": "x", **extra}


def test_a_device_is_refused_without_reading_it():
    issue = issue_of(csv_spec("/dev/zero"), pointer="/doe/setpoint")
    assert issue.pointer == "/doe/setpoint/file"
    assert "not a regular file" in issue.message


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    assert "not a regular file" in issue_of(csv_spec(fifo)).message


def test_a_file_above_the_byte_bound_is_refused(tmp_path, monkeypatch):
    path = tmp_path / "big.csv"
    path.write_text("time,x\n" + "".join(f"{i},1\n" for i in range(100)))
    monkeypatch.setattr(signals, "MAX_CSV_BYTES", 64)
    issue = issue_of(csv_spec(path))
    assert issue.pointer == "/file" and "larger than 64 bytes" in issue.message


def test_a_file_that_reports_no_size_is_read_no_further_than_the_bound(monkeypatch):
    # Files under /proc report size 0 whatever they hold; the bound holds for them too.
    monkeypatch.setattr(signals, "MAX_CSV_BYTES", 4)
    issue = issue_of(csv_spec("/proc/self/environ"))
    assert "larger than 4 bytes" in issue.message


def test_more_rows_than_the_bound_are_refused(tmp_path, monkeypatch):
    path = tmp_path / "long.csv"
    path.write_text("time,x\n0,1\n1,1\n2,1\n3,1\n")
    monkeypatch.setattr(signals, "MAX_CSV_ROWS", 3)
    assert "more than 3 data rows" in issue_of(csv_spec(path)).message


def test_a_line_above_the_length_bound_is_refused(tmp_path, monkeypatch):
    path = tmp_path / "wide.csv"
    path.write_text("time,x\n0,1\n1," + "1" * 40 + "\n")
    monkeypatch.setattr(signals, "MAX_CSV_LINE", 20)
    assert "longer than 20 characters (line 3)" in issue_of(csv_spec(path)).message


@pytest.mark.parametrize("path", ["/etc/passwd", "/proc/self/environ"])
def test_a_server_file_read_as_a_series_is_never_quoted(path):
    content = open(path, "rb").read().decode(errors="replace")
    words = {w for w in content.replace("\0", "\n").replace(":", "\n").split() if len(w) > 3}
    for spec in (csv_spec(path), csv_spec(path, time_column="x", column="time")):
        issue = issue_of(spec)
        assert not [w for w in words if w in issue.message.replace(path, "")], issue.message


def test_a_cell_is_not_quoted_in_its_error(tmp_path):
    path = tmp_path / "text.csv"
    path.write_text("time,x\n0,1\n1,secret-word\n")
    issue = issue_of(csv_spec(path))
    assert "row 3" in issue.message and "secret-word" not in issue.message


def test_bytes_that_are_not_utf8_are_named_but_not_shown(tmp_path):
    path = tmp_path / "latin.csv"
    path.write_bytes(b"time,x\n0,\xff\xfe\n")
    assert issue_of(csv_spec(path)).message.endswith("is not UTF-8 text.")


def test_an_uploaded_series_is_named_by_its_id_not_its_path(tmp_path):
    path = tmp_path / "stored-abc123.csv"
    path.write_text("time,y\n0,1\n")
    issue = issue_of({"function": "csv", "series": 7, "file": str(path), "column": "x"})
    assert issue.pointer == "/column"
    assert "uploaded series 7" in issue.message and "stored-abc123" not in issue.message


def test_a_series_without_its_file_is_an_error_at_series():
    issues = check_spec({"function": "csv", "series": 7, "column": "x"}, pointer="/doe/setpoint")
    assert [i.pointer for i in issues] == ["/doe/setpoint/series"]


def test_the_table_cache_keeps_a_bounded_number_of_tables(tmp_path):
    for i in range(signals._CACHE_SIZE + 5):
        path = tmp_path / f"s{i}.csv"
        path.write_text(f"time,x\n0,{i}\n1,{i}\n")
        assert evaluate(csv_spec(path), np.array([0.5]), default_time=0.0).tolist() == [i]
    assert len(signals._TABLE_CACHE) == signals._CACHE_SIZE


def test_describe_csv_gives_the_header_and_the_number_of_data_rows(tmp_path):
    path = tmp_path / "trend.csv"
    path.write_text("time, T_out ,valve\n0,1,2\n\n10,3,4\n20,2,5\n")
    info = signals.describe_csv(path)
    assert info.columns == ("time", "T_out", "valve") and info.n_rows == 3


@pytest.mark.parametrize("text", ["", "time,x\n", "time,time\n0,1\n", "time,,x\n0,1,2\n"], ids=repr)
def test_describe_csv_refuses_what_cannot_be_a_series(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        signals.describe_csv(path)
    assert caught.value.issues[0].pointer == "/file"


def test_a_spreadsheet_export_with_bom_and_crlf_reads_as_written(tmp_path):
    path = tmp_path / "export.csv"
    path.write_bytes(b"\xef\xbb\xbftime,x\r\n0,1\r\n10,3\r\n")
    assert evaluate(csv_spec(path), np.array([5.0]), default_time=0.0).tolist() == [2.0]
    assert signals.describe_csv(path).columns == ("time", "x")
