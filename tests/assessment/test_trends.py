"""Trend CSV import against hand-made files: layouts, time stamps, DST, units, gaps, errors."""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest

from assessment.measured.trends import TrendError, read_trend, resample
from assessment.measured.units import UnitError, convert

T0 = datetime(2026, 6, 1, 10, 0, tzinfo=UTC).timestamp()


def write(tmp_path, text: str, name: str = "trend.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# -- units ------------------------------------------------------------------------------------


def test_temperature_units_convert_affinely():
    assert convert([20.0, -40.0], "degC", "K") == pytest.approx([293.15, 233.15])
    assert convert([68.0, -40.0], "degF", "degC") == pytest.approx([20.0, -40.0])


def test_flow_and_power_units_convert_by_scale():
    assert convert([3.6], "m3/h", "m3/s") == pytest.approx([1e-3])
    assert convert([1.5], "l/s", "m3/h") == pytest.approx([5.4])
    assert convert([45.0], "kW", "W") == pytest.approx([45000.0])
    assert convert([50.0], "%", "1") == pytest.approx([0.5])


def test_units_of_different_dimensions_do_not_convert():
    with pytest.raises(UnitError) as info:
        convert([1.0], "m3/h", "K")
    assert info.value.code == "unit_mismatch"


# -- layouts and number formats ----------------------------------------------------------------


def test_wide_layout_with_iso_offsets(tmp_path):
    path = write(
        tmp_path,
        "time,T_air_out,pump\n"
        "2026-06-01T12:00:00+02:00,290.5,30\n"
        "2026-06-01T12:01:00+02:00,290.7,31\n",
    )
    trend = read_trend(path)
    t, v = trend.points["T_air_out"]
    assert t.tolist() == [T0, T0 + 60]
    assert v.tolist() == [290.5, 290.7]
    assert trend.points["pump"][1].tolist() == [30.0, 31.0]


def test_semicolon_decimal_comma_and_header_units(tmp_path):
    path = write(
        tmp_path,
        "Zeitstempel;T_air_out [°C];V_flow (m3/h)\n"
        "2026-06-01T10:00:00Z;17,5;1,8\n"
        "2026-06-01T10:01:00Z;18,0;3,6\n",
    )
    trend = read_trend(path, target_units={"T_air_out": "K", "V_flow": "m3/s"})
    assert trend.points["T_air_out"][1] == pytest.approx([290.65, 291.15])
    assert trend.points["V_flow"][1] == pytest.approx([5e-4, 1e-3])
    assert trend.units == {"T_air_out": "K", "V_flow": "m3/s"}


def test_units_option_overrides_the_header(tmp_path):
    path = write(tmp_path, "time,T [K]\n0,20\n60,21\n")
    trend = read_trend(path, units={"T": "degC"}, target_units={"T": "K"})
    assert trend.points["T"][1] == pytest.approx([293.15, 294.15])


def test_long_layout_with_unit_column(tmp_path):
    path = write(
        tmp_path,
        "point,time,value,unit\n"
        "T_air_out,2026-06-01T10:00:00Z,20.0,degC\n"
        "pump,2026-06-01T10:00:00Z,40,%\n"
        "T_air_out,2026-06-01T10:05:00Z,21.0,degC\n",
    )
    trend = read_trend(path, target_units={"T_air_out": "K", "pump": "%"})
    t, v = trend.points["T_air_out"]
    assert t.tolist() == [T0, T0 + 300]
    assert v == pytest.approx([293.15, 294.15])
    assert trend.points["pump"][1].tolist() == [40.0]


def test_epoch_seconds(tmp_path):
    path = write(tmp_path, f"timestamp,y\n{T0:.0f},1\n{T0 + 30:.0f},2\n")
    assert read_trend(path).points["y"][0].tolist() == [T0, T0 + 30]


def test_named_time_column_that_is_not_first(tmp_path):
    path = write(tmp_path, "y,stamp\n1,2026-06-01T10:00:00Z\n2,2026-06-01T10:00:10Z\n")
    assert read_trend(path, time_column="stamp").points["y"][0].tolist() == [T0, T0 + 10]


def test_german_local_format_with_time_zone(tmp_path):
    path = write(tmp_path, "Datum;y\n01.06.2026 12:00:00;1\n01.06.2026 12:00:30;2\n")
    trend = read_trend(path, timezone="Europe/Berlin")
    assert trend.points["y"][0].tolist() == [T0, T0 + 30]


# -- daylight saving time ----------------------------------------------------------------------


def _local_rows(stamps: list[str]) -> str:
    return "time,y\n" + "".join(f"{s},{i}\n" for i, s in enumerate(stamps))


def test_repeated_hour_when_dst_ends_is_placed_by_order(tmp_path):
    # Europe/Berlin, 25 Oct 2026: 03:00 CEST -> 02:00 CET; 02:00-03:00 local occurs twice.
    stamps = ["01:30", "02:00", "02:30", "02:00", "02:30", "03:00"]
    path = write(tmp_path, _local_rows([f"2026-10-25 {s}:00" for s in stamps]))
    trend = read_trend(path, timezone="Europe/Berlin")
    t = trend.points["y"][0]
    start = datetime(2026, 10, 24, 23, 30, tzinfo=UTC).timestamp()  # 01:30 CEST
    assert t.tolist() == [start + 1800 * k for k in range(6)]
    assert any("repeats" in note for note in trend.notes)


def test_skipped_hour_when_dst_starts_is_left_out_and_reported(tmp_path):
    # Europe/Berlin, 29 Mar 2026: 02:00 CET -> 03:00 CEST; 02:00-03:00 local does not exist.
    stamps = ["01:30", "02:30", "03:00", "03:30"]
    path = write(tmp_path, _local_rows([f"2026-03-29 {s}:00" for s in stamps]))
    trend = read_trend(path, timezone="Europe/Berlin")
    t, v = trend.points["y"]
    start = datetime(2026, 3, 29, 0, 30, tzinfo=UTC).timestamp()  # 01:30 CET
    assert t.tolist() == [start, start + 1800, start + 3600]
    assert v.tolist() == [0.0, 2.0, 3.0]
    assert any("do not exist" in note and "lines 3-3" in note for note in trend.notes)


# -- resampling --------------------------------------------------------------------------------


def test_change_of_value_point_holds_its_last_value(tmp_path):
    # 'valve' logs only when it changes; 'T' every 60 s keeps the logger's rows coming.
    rows = ["time,T,valve"] + [
        f"{T0 + 60 * k:.0f},{290 + k},{'' if k % 5 else k}" for k in range(11)
    ]
    trend = read_trend(write(tmp_path, "\n".join(rows) + "\n"))
    s = resample(trend, step=30.0, max_gap=120.0, change_of_value=["valve"])
    assert s.valid.all()
    assert s.values["valve"][:11].tolist() == [0.0] * 10 + [5.0]
    assert s.values["T"][:4].tolist() == [290.0, 290.0, 291.0, 291.0]


def test_irregular_samples_are_held_onto_the_grid(tmp_path):
    path = write(
        tmp_path, f"time,y\n{T0:.0f},1\n{T0 + 7:.0f},2\n{T0 + 31:.0f},3\n{T0 + 60:.0f},4\n"
    )
    s = resample(read_trend(path), step=10.0, max_gap=60.0)
    assert s.t[0] == T0
    assert s.values["y"].tolist() == [1.0, 2.0, 2.0, 2.0, 3.0, 3.0, 4.0]


def test_a_gap_longer_than_the_limit_is_cut_out_not_interpolated(tmp_path):
    times = [0, 60, 120, 900, 960]
    path = write(tmp_path, "time,y\n" + "".join(f"{T0 + s:.0f},{s}\n" for s in times))
    s = resample(read_trend(path), step=60.0, max_gap=300.0)
    assert s.values["y"][:3].tolist() == [0.0, 60.0, 120.0]
    assert np.isnan(s.values["y"][3:15]).all()  # 180 s .. 840 s
    assert s.values["y"][15:].tolist() == [900.0, 960.0]
    assert s.gaps == [(T0 + 180, T0 + 840)]
    assert s.segments() == [(0, 3), (15, 17)]


def test_a_short_pause_is_held_over(tmp_path):
    path = write(tmp_path, f"time,y\n{T0:.0f},1\n{T0 + 240:.0f},2\n")
    s = resample(read_trend(path), step=60.0, max_gap=300.0)
    assert s.values["y"].tolist() == [1.0, 1.0, 1.0, 1.0, 2.0]
    assert s.gaps == []


# -- bad files ---------------------------------------------------------------------------------


def test_no_time_column(tmp_path):
    path = write(tmp_path, "a,b\nsecret-value,1\n")
    with pytest.raises(TrendError) as info:
        read_trend(path)
    assert info.value.code == "trend_no_time_column"
    assert "secret-value" not in info.value.message


def test_named_time_column_missing(tmp_path):
    with pytest.raises(TrendError) as info:
        read_trend(write(tmp_path, "a,b\n0,1\n"), time_column="when")
    assert info.value.code == "trend_no_time_column"
    assert "'when'" in info.value.message


def test_unparseable_date_names_its_line_and_not_its_content(tmp_path):
    path = write(tmp_path, "time,y\n2026-06-01T10:00:00Z,1\n2026-13-45 99:99,2\n")
    with pytest.raises(TrendError) as info:
        read_trend(path)
    assert (info.value.code, info.value.line) == ("trend_bad_time", 3)
    assert "line 3" in info.value.message
    assert "2026-13" not in info.value.message


def test_local_time_without_a_zone_is_an_error(tmp_path):
    with pytest.raises(TrendError) as info:
        read_trend(write(tmp_path, "time,y\n2026-06-01 10:00:00,1\n"))
    assert info.value.code == "trend_bad_time"
    assert "time zone" in info.value.message


def test_non_numeric_cell_names_line_and_column_number(tmp_path):
    path = write(tmp_path, "time,Secret Header,y\n0,1,2\n60,oops,3\n")
    with pytest.raises(TrendError) as info:
        read_trend(path)
    assert (info.value.code, info.value.line, info.value.column) == ("trend_not_numeric", 3, 2)
    assert "Secret Header" not in info.value.message and "oops" not in info.value.message


def test_non_numeric_cell_of_a_named_point_names_the_point(tmp_path):
    path = write(tmp_path, "time,y\n0,1\n60,oops\n")
    with pytest.raises(TrendError) as info:
        read_trend(path, points=["y"])
    assert "column 'y'" in info.value.message


def test_unit_that_does_not_convert(tmp_path):
    path = write(tmp_path, "time,y [m3/h]\n0,1\n")
    with pytest.raises(TrendError) as info:
        read_trend(path, target_units={"y": "K"})
    assert info.value.code == "unit_mismatch"
    assert info.value.column == "y"


def test_unknown_unit(tmp_path):
    path = write(tmp_path, "time,y [furlong]\n0,1\n")
    with pytest.raises(TrendError) as info:
        read_trend(path, target_units={"y": "K"})
    assert info.value.code == "unit_invalid"


@pytest.mark.parametrize(
    ("options", "code"),
    [
        ({"max_bytes": 10}, "trend_too_large"),
        ({"max_rows": 2}, "trend_too_many_rows"),
        ({"max_line": 5}, "trend_line_too_long"),
    ],
)
def test_reading_is_bounded(tmp_path, options, code):
    path = write(tmp_path, "time,y\n0,1\n60,2\n120,3\n")
    with pytest.raises(TrendError) as info:
        read_trend(path, **options)
    assert info.value.code == code


def test_unknown_time_zone(tmp_path):
    with pytest.raises(TrendError) as info:
        read_trend(write(tmp_path, "time,y\n0,1\n"), timezone="Mars/Olympus")
    assert info.value.code == "trend_timezone"


def test_empty_cells_and_nan_are_missing_values(tmp_path):
    path = write(tmp_path, "time,y\n0,1\n60,\n120,nan\n180,4\n")
    t, v = read_trend(path).points["y"]
    assert t.tolist() == [0.0, 180.0] and v.tolist() == [1.0, 4.0]
    assert not math.isnan(v.sum())


def test_target_units_come_from_the_model_description(tmp_path):
    from assessment.fmi.fmu_description import describe_model
    from assessment.measured.trends import model_units
    from models import fmu_path

    info = describe_model(fmu_path("reheater"))
    units = model_units(info, {"air out": "T_air_out", "flow": "V_flow_primary"})
    assert units == {"air out": "K", "flow": "m3/s"}
    path = write(tmp_path, "time,air out [degC],flow [m3/h]\n0,20,3.6\n")
    trend = read_trend(path, target_units=units)
    assert trend.points["air out"][1] == pytest.approx([293.15])
    assert trend.points["flow"][1] == pytest.approx([1e-3])


def test_an_unknown_unit_from_the_file_is_not_echoed_when_it_is_no_unit(tmp_path):
    path = write(tmp_path, "time,y [<script>alert-1</script>]\n0,1\n")
    with pytest.raises(TrendError) as info:
        read_trend(path, target_units={"y": "K"})
    assert "script" not in info.value.message
