"""Trends a BMS really exports, each read right or refused with the file's name, line, column
and a remedy: thousands grouping, the repeated DST hour of a point logged on change of value,
a clock set back, repeated stamps, the decimal mark of the whole file, encodings, German long
headers, a point logged once."""

from __future__ import annotations

import codecs
from datetime import UTC, datetime

import numpy as np
import pytest

from assessment.measured.trends import TrendError, read_trend, resample

T0 = datetime(2026, 6, 1, 10, 0, tzinfo=UTC).timestamp()
# 25 Oct 2026 in Europe/Berlin: 03:00 CEST -> 02:00 CET, 02:00-03:00 local happens twice.
CEST_0200 = datetime(2026, 10, 25, 0, 0, tzinfo=UTC).timestamp()  # the first 02:00 local


def write(tmp_path, text: str, name: str = "trend.csv", encoding: str = "utf-8"):
    path = tmp_path / name
    path.write_bytes(text.encode(encoding))
    return path


# -- numbers -------------------------------------------------------------------------------------


def test_thousands_grouping_in_a_decimal_comma_file_is_read_as_grouping(tmp_path):
    path = write(
        tmp_path,
        "Zeit;Leistung [W];T [degC]\n"
        "01.06.2026 12:00:00;7.500;21,5\n"
        "01.06.2026 12:01:00;7.500,0;21,6\n"
        "01.06.2026 12:02:00;12.250,5;21,7\n",
    )
    trend = read_trend(path, timezone="Europe/Berlin")
    assert trend.points["Leistung"][1].tolist() == [7500.0, 7500.0, 12250.5]
    assert trend.points["T"][1].tolist() == [21.5, 21.6, 21.7]
    assert any("thousands grouping" in n and "line 2" in n for n in trend.notes)


def test_a_point_that_is_no_grouping_in_a_decimal_comma_file_is_refused_with_a_remedy(tmp_path):
    path = write(tmp_path, "Zeit;a;b\n0;21,5;1\n60;7.5;2\n", name="export.csv")
    with pytest.raises(TrendError) as info:
        read_trend(path)
    message = info.value.message
    assert message.startswith("export.csv: line 3, column 2: a decimal point while line 2")
    assert "give the file's decimal mark" in message and info.value.line == 3
    with pytest.raises(TrendError) as info:
        read_trend(path, decimal=",")
    message = info.value.message
    assert message.startswith("export.csv: line 3, column 2: not a number")
    assert "not a thousands grouping" in message and "give the decimal mark" in message


def test_numbers_that_read_either_way_are_refused_unless_the_decimal_mark_is_given(tmp_path):
    path = write(tmp_path, "Zeit;P\n0;7.500\n60;12.250\n", name="power.csv")
    with pytest.raises(TrendError) as info:
        read_trend(path)
    assert info.value.code == "trend_decimal_ambiguous"
    assert info.value.message.startswith("power.csv: line 2, column 2")
    assert "give the file's decimal mark" in info.value.message
    assert read_trend(path, decimal=",").points["P"][1].tolist() == [7500.0, 12250.0]
    assert read_trend(path, decimal=".").points["P"][1].tolist() == [7.5, 12.25]


def test_the_decimal_mark_is_detected_over_the_whole_file(tmp_path):
    # 250 rows of whole numbers, then the first decimal comma at line 252.
    rows = [f"{60 * k};{20 + k % 3}" for k in range(250)] + ["15000;21,5", "15060;21,75"]
    path = write(tmp_path, "time;T\n" + "\n".join(rows) + "\n")
    values = read_trend(path).points["T"][1]
    assert values[-2:].tolist() == [21.5, 21.75] and values.size == 252
    assert read_trend(path).found["decimal"] == ","


def test_the_separator_is_the_one_that_splits_every_line_alike(tmp_path):
    # A comma in the header's names: the semicolon still splits every line in 3.
    path = write(tmp_path, "Zeit;Ventil, Stellung [%];Pumpe, Drehzahl [%]\n0;1,5;2\n60;3;4,25\n")
    trend = read_trend(path)
    assert trend.found["separator"] == ";"
    assert trend.points["Ventil, Stellung"][1].tolist() == [1.5, 3.0]


def test_quoted_cells_are_read(tmp_path):
    path = write(tmp_path, '"Zeit";"T [degC]"\n"0";"21,5"\n"60";"22,0"\n')
    assert read_trend(path).points["T"][1].tolist() == [21.5, 22.0]


# -- encodings ---------------------------------------------------------------------------------


TEXT = "Zeit;T_außen [°C];Pumpe [%]\n01.06.2026 12:00:00;17,5;30\n01.06.2026 12:00:30;18;31\n"


@pytest.mark.parametrize(
    ("encoding", "bom"),
    [
        ("utf-8", b""),
        ("utf-8", codecs.BOM_UTF8),
        ("cp1252", b""),
        ("utf-16-le", codecs.BOM_UTF16_LE),
        ("utf-16-be", codecs.BOM_UTF16_BE),
        ("utf-16-le", b""),
    ],
)
def test_utf8_cp1252_and_utf16_with_or_without_bom(tmp_path, encoding, bom):
    path = tmp_path / "export.csv"
    path.write_bytes(bom + TEXT.encode(encoding))
    trend = read_trend(path, timezone="Europe/Berlin", target_units={"T_außen": "K"})
    assert trend.points["T_außen"][1] == pytest.approx([290.65, 291.15])
    assert trend.points["T_außen"][0].tolist() == [T0, T0 + 30]
    assert trend.units["T_außen"] == "K"


# -- long layouts ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "head",
    ["Zeit;Datenpunkt;Wert;Einheit", "Time;Point;Value;Unit", "Zeitstempel;Name;Messwert;Einheit"],
)
def test_german_and_english_long_headers(tmp_path, head):
    path = write(
        tmp_path,
        f"{head}\n"
        "01.06.2026 12:00:00;pump;40;%\n"
        "01.06.2026 12:00:00;air out;17,5;°C\n"
        "01.06.2026 12:01:00;air out;291,15;K\n"
        "01.06.2026 12:02:00;pump;41;%\n",
    )
    trend = read_trend(path, timezone="Europe/Berlin", target_units={"air out": "K"})
    assert trend.found["layout"] == "long"
    assert trend.points["air out"][1] == pytest.approx([290.65, 291.15])  # each row converted
    assert trend.points["pump"][0].tolist() == [T0, T0 + 120]


# -- clocks ------------------------------------------------------------------------------------


def test_a_change_of_value_sample_in_the_repeated_hour_is_placed_by_the_rows_order(tmp_path):
    # T logs every 20 min; the valve changes once, in the second 02:30 (CET).
    stamps = ["01:40", "02:00", "02:20", "02:40", "02:00", "02:20", "02:30", "02:40", "03:00"]
    valve = ["10", "", "", "", "", "", "55", "", ""]
    rows = [
        f"2026-10-25 {s}:00;{20 + k};{v}"
        for k, (s, v) in enumerate(zip(stamps, valve, strict=True))
    ]
    path = write(tmp_path, "time;T;valve\n" + "\n".join(rows) + "\n")
    trend = read_trend(path, timezone="Europe/Berlin")
    t, v = trend.points["valve"]
    second_0230 = CEST_0200 + 3600 + 1800  # 02:30 CET = 01:30 UTC
    assert t.tolist() == [CEST_0200 - 1200, second_0230] and v.tolist() == [10.0, 55.0]
    assert np.all(np.diff(trend.points["T"][0]) > 0)


def test_a_clock_set_back_is_refused_with_its_line(tmp_path):
    rows = [f"01.06.2026 12:{m:02d}:00;{m}" for m in range(0, 30)]
    rows.insert(20, "01.06.2026 12:10:00;99")  # the clock set back 10 min at line 22
    path = write(tmp_path, "Zeit;y\n" + "\n".join(rows) + "\n", name="ahu.csv")
    with pytest.raises(TrendError) as info:
        read_trend(path, timezone="Europe/Berlin")
    assert info.value.code == "trend_time_order" and info.value.line == 22
    assert info.value.message.startswith("ahu.csv: line 22")
    assert "sort" in info.value.message
    trend = read_trend(path, timezone="Europe/Berlin", order="sort", duplicates="mean")
    t, v = trend.points["y"]
    assert np.all(np.diff(t) > 0) and t.size == 30
    assert v[10] == pytest.approx((10 + 99) / 2)  # 12:10 logged twice, averaged
    assert any("sorted by time" in n and "line 22" in n for n in trend.notes)
    assert any("averaged" in n for n in trend.notes)


def test_repeated_stamps_are_refused_by_default_and_averaged_on_request(tmp_path):
    path = write(tmp_path, "time,y,z\n0,1,5\n60,2,\n60,4,7\n120,5,8\n", name="dup.csv")
    with pytest.raises(TrendError) as info:
        read_trend(path)
    assert info.value.code == "trend_duplicate_time"
    assert info.value.message.startswith("dup.csv: lines 3 and 4 have the same time stamp")
    trend = read_trend(path, duplicates="mean")
    assert trend.points["y"][1].tolist() == [1.0, 3.0, 5.0]
    assert trend.points["z"][1].tolist() == [5.0, 7.0, 8.0]  # z logged once at 60 s
    assert trend.row_times.tolist() == [0.0, 60.0, 120.0]


def test_repeated_stamps_of_one_point_in_a_long_file_are_refused(tmp_path):
    path = write(tmp_path, "point,time,value\na,0,1\nb,0,2\na,60,3\na,60,4\n")
    with pytest.raises(TrendError) as info:
        read_trend(path)
    assert info.value.code == "trend_duplicate_time" and info.value.line == 5
    assert read_trend(path, duplicates="mean").points["a"][1].tolist() == [1.0, 3.5]


def test_the_message_names_the_file_it_is_given_not_the_path(tmp_path):
    path = write(tmp_path, "time;v\n0;1\n60;abc\n", name="tmpgjidrgpj.csv")
    with pytest.raises(TrendError) as info:
        read_trend(path, name="Lüftung 3 Export.csv")
    assert info.value.message.startswith("Lüftung 3 Export.csv: line 3, column 2")
    assert "tmp" not in info.value.message


# -- resampling --------------------------------------------------------------------------------


def test_a_constant_point_logged_once_is_held_with_a_note(tmp_path):
    rows = [f"{T0 + 60 * k:.0f},{290 + 0.1 * k:.1f},{'' if k else '100'}" for k in range(61)]
    trend = read_trend(write(tmp_path, "time,T,valve\n" + "\n".join(rows) + "\n"))
    s = resample(trend, step=60.0, max_gap=120.0)
    assert s.valid.all() and s.values["valve"].tolist() == [100.0] * 61
    assert any("'valve' is logged once" in n and "held constant" in n for n in s.notes)


@pytest.mark.parametrize("decimal", [".", ","])
def test_the_vectorised_numbers_are_pythons_float_of_the_text(tmp_path, decimal):
    rng = np.random.default_rng(3)
    values = np.concatenate(
        [
            rng.normal(0, 1e3, 300),
            rng.uniform(-1, 1, 300) * 10.0 ** rng.integers(-6, 9, 300),
            [0.0, -0.0, 1e15, 123456789012345.0, 0.1, 291.15],
        ]
    )
    texts = [f"{v:.{int(k) % 9}f}" for k, v in enumerate(values)]
    texts += ["1234567890123456789", "1e-3", "-2.5E2"]  # read one by one
    sep = "," if decimal == "." else ";"
    rows = [f"{60 * k}{sep}{t.replace('.', decimal)}" for k, t in enumerate(texts)]
    path = write(tmp_path, f"time{sep}x\n" + "\n".join(rows) + "\n")
    got = read_trend(path, decimal=decimal).points["x"][1]
    assert got.tolist() == [float(t) for t in texts]  # exactly, bit for bit
