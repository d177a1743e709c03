"""Input functions against hand values; csv reading and its errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from assessment.doe.signals import check_spec, evaluate, resolve, varied_parameters
from assessment.errors import ConfigError


def values(spec: dict, times: list[float], *, default_time: float = 1800.0, **kw) -> list:
    return evaluate(spec, np.array(times), default_time=default_time, **kw).tolist()


# -- parameters ----------------------------------------------------------------------------------


def test_varied_parameters_lists_the_ranges_in_a_fixed_order():
    spec = {
        "function": "step",
        "final": {"min": 290.0, "max": 298.0},
        "initial": {"min": 290, "max": 298},
        "time": 1800.0,
    }
    assert list(varied_parameters(spec).items()) == [
        ("initial", (290.0, 298.0)),
        ("final", (290.0, 298.0)),
    ]
    assert varied_parameters({"function": "constant", "value": 291.55}) == {}


def test_range_with_min_above_max_names_its_pointer():
    spec = {"function": "constant", "value": {"min": 5, "max": 1}}
    with pytest.raises(ConfigError) as caught:
        varied_parameters(spec, pointer="/doe/disturbances/0")
    assert caught.value.issues[0].pointer == "/doe/disturbances/0/value"


def test_resolve_replaces_the_ranges_and_leaves_the_input_alone():
    spec = {"function": "step", "initial": {"min": 290, "max": 298}, "final": 297.0}
    resolved = resolve(spec, {"initial": 291.5})
    assert resolved == {"function": "step", "initial": 291.5, "final": 297.0}
    assert spec["initial"] == {"min": 290, "max": 298}


@pytest.mark.parametrize("given", [{}, {"initial": 1.0, "final": 2.0}])
def test_resolve_rejects_values_that_do_not_match_the_ranges(given):
    spec = {"function": "step", "initial": {"min": 290, "max": 298}, "final": 297.0}
    with pytest.raises(ValueError, match="do not match"):
        resolve(spec, given)


# -- functions at chosen times -------------------------------------------------------------------


def test_constant():
    assert values({"function": "constant", "value": 291.55}, [0, 5000]) == [291.55, 291.55]


def test_step_before_at_and_after_its_time():
    spec = {"function": "step", "initial": 291.5, "final": 297.0, "time": 1000.0}
    assert values(spec, [999.0, 1000.0, 1001.0]) == [291.5, 297.0, 297.0]


def test_step_time_defaults_to_the_initialization_time():
    spec = {"function": "step", "initial": 1.0, "final": 2.0}
    assert values(spec, [1799.0, 1800.0], default_time=1800.0) == [1.0, 2.0]


def test_ramp_start_midpoint_and_end():
    spec = {"function": "ramp", "initial": 10.0, "final": 20.0, "time": 100.0, "duration": 50.0}
    assert values(spec, [99.0, 100.0, 125.0, 150.0, 200.0]) == [10.0, 10.0, 15.0, 20.0, 20.0]


def test_ramp_of_zero_duration_is_a_step():
    spec = {"function": "ramp", "initial": 10.0, "final": 20.0, "time": 100.0, "duration": 0.0}
    assert values(spec, [99.9, 100.0]) == [10.0, 20.0]


def test_sine_at_quarter_periods():
    spec = {"function": "sine", "offset": 5.0, "amplitude": 2.0, "period": 40.0, "time": 100.0}
    got = values(spec, [99.0, 100.0, 110.0, 120.0, 130.0])
    assert got == pytest.approx([5.0, 5.0, 7.0, 5.0, 3.0], abs=1e-12)


def test_sine_phase():
    spec = {
        "function": "sine",
        "offset": 0.0,
        "amplitude": 1.0,
        "period": 40.0,
        "phase": math.pi / 2,
        "time": 0.0,
    }
    assert values(spec, [0.0, 10.0, 20.0]) == pytest.approx([1.0, 0.0, -1.0], abs=1e-12)


def test_pulse_edges():
    spec = {
        "function": "pulse",
        "low": 0.0,
        "high": 1.0,
        "period": 10.0,
        "width": 3.0,
        "time": 100.0,
    }
    times = [99.9, 100.0, 102.9, 103.0, 109.9, 110.0, 112.9, 113.0]
    assert values(spec, times) == [0, 1, 1, 0, 0, 1, 1, 0]


def test_unresolved_spec_cannot_be_evaluated():
    with pytest.raises(ValueError, match="not resolved"):
        values({"function": "constant", "value": {"min": 1, "max": 2}}, [0.0])


# -- csv -----------------------------------------------------------------------------------------


@pytest.fixture
def table(tmp_path):
    path = tmp_path / "weather.csv"
    path.write_text("time,T_out,other\n0,1,9\n10,3,9\n20,2,9\n")
    return path


TIMES = [-5.0, 0.0, 5.0, 10.0, 15.0, 20.0, 30.0]


def test_csv_linear_interpolation_holds_the_end_values(table):
    spec = {"function": "csv", "file": str(table), "column": "T_out"}
    assert values(spec, TIMES) == [1.0, 1.0, 2.0, 3.0, 2.5, 2.0, 2.0]


def test_csv_hold_keeps_the_last_row_at_or_before_t(table):
    spec = {"function": "csv", "file": str(table), "column": "T_out", "interpolation": "hold"}
    assert values(spec, TIMES) == [1.0, 1.0, 1.0, 3.0, 3.0, 2.0, 2.0]


def test_csv_relative_path_and_time_column(tmp_path):
    (tmp_path / "m.csv").write_text("t_s,x\n0,0\n100,50\n")
    spec = {"function": "csv", "file": "m.csv", "column": "x", "time_column": "t_s"}
    assert values(spec, [50.0], base_dir=tmp_path) == [25.0]


def test_csv_file_edited_between_reads_is_read_again(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("time,x\n0,1\n1,1\n")
    spec = {"function": "csv", "file": str(path), "column": "x"}
    assert values(spec, [0.5]) == [1.0]
    path.write_text("time,x\n0,2\n1,2\n2,2\n")
    assert values(spec, [0.5]) == [2.0]


def test_missing_csv_file_names_the_file(tmp_path):
    spec = {"function": "csv", "file": "nowhere.csv", "column": "x"}
    with pytest.raises(ConfigError) as caught:
        values(spec, [0.0], base_dir=tmp_path, pointer="/doe/disturbances/1")
    issue = caught.value.issues[0]
    assert issue.pointer == "/doe/disturbances/1/file"
    assert "nowhere.csv" in issue.message and "does not exist" in issue.message


def test_missing_csv_column_names_the_column_and_the_file(table):
    spec = {"function": "csv", "file": str(table), "column": "T_in"}
    with pytest.raises(ConfigError) as caught:
        values(spec, [0.0], pointer="/doe/setpoint")
    issue = caught.value.issues[0]
    assert issue.pointer == "/doe/setpoint/column"
    assert "'T_in'" in issue.message and "weather.csv" in issue.message
    assert "T_out" not in issue.message  # the header is the file's content: never quoted


def test_missing_time_column_points_at_time_column(table):
    spec = {"function": "csv", "file": str(table), "column": "T_out", "time_column": "t"}
    with pytest.raises(ConfigError) as caught:
        values(spec, [0.0])
    assert caught.value.issues[0].pointer == "/time_column"


@pytest.mark.parametrize("rows", ["0,1\n10,2\n10,3\n", "0,1\n10,2\n5,3\n"])
def test_non_monotonic_time_is_an_error_naming_file_and_column(tmp_path, rows):
    path = tmp_path / "bad.csv"
    path.write_text("time,x\n" + rows)
    spec = {"function": "csv", "file": str(path), "column": "x"}
    with pytest.raises(ConfigError) as caught:
        values(spec, [0.0])
    message = caught.value.issues[0].message
    assert "bad.csv" in message and "'x'" in message and "row 4" in message


def test_csv_cell_that_is_not_a_number_names_its_row(tmp_path):
    path = tmp_path / "text.csv"
    path.write_text("time,x\n0,1\n1,warm\n")
    with pytest.raises(ConfigError, match="row 3"):
        values({"function": "csv", "file": str(path), "column": "x"}, [0.0])


# -- check_spec ----------------------------------------------------------------------------------


def test_check_spec_finds_what_the_schema_cannot(tmp_path):
    spec = {
        "function": "pulse",
        "low": 0,
        "high": 1,
        "period": {"min": 0, "max": 10},
        "width": 12,
        "time": -1,
    }
    issues = check_spec(spec, pointer="/doe/setpoint")
    pointers = sorted(i.pointer for i in issues)
    assert pointers == ["/doe/setpoint/period", "/doe/setpoint/time", "/doe/setpoint/width"]
    csv_spec = {"function": "csv", "file": "none.csv", "column": "x"}
    assert [i.pointer for i in check_spec(csv_spec, base_dir=tmp_path)] == ["/file"]
    good = {"function": "sine", "offset": 0, "amplitude": 1, "period": {"min": 60, "max": 600}}
    assert check_spec(good) == []
