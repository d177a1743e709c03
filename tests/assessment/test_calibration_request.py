"""Every numeric field of a calibration request is checked at its JSON pointer before anything
runs: finite, ordered, inside the parameter's declared range, distinct tuners, intervals inside
the trend and longer than the warm-up, a stated maximum of max_evaluations."""

from __future__ import annotations

import copy

import pytest

from assessment.errors import ConfigError
from assessment.measured.calibration_config import calibration_schema, load_calibration
from assessment.measured.synthetic import reheater_problem


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    return reheater_problem(tmp_path_factory.mktemp("synthetic-request"), hours=2.0)


@pytest.fixture
def config(problem) -> dict:
    out = copy.deepcopy(problem["config"])
    out["validation"] = {"start": 3600.0, "stop": 5000.0}
    out["warmup"] = 600.0  # the 2 h trend holds 1.48 h of samples: intervals of 1400 s and up
    return out


def issues(config: dict) -> dict[str, str]:
    with pytest.raises(ConfigError) as info:
        load_calibration(config)
    return {i.pointer: i.message for i in info.value.issues}


def test_the_base_request_loads(config):
    assert len(load_calibration(config).tuners) == 4


def test_a_held_value_that_is_not_a_number_is_named_not_a_traceback(config):
    config["parameters"]["V_flow_max"] = "fast"
    config["tuners"][0].pop("start", None)
    got = issues(config)
    assert got == {"/parameters/V_flow_max": "'fast' is not a number (the tuner's start)"}


def test_bounds_whose_range_is_not_finite_are_refused(config):
    config["tuners"][1]["bounds"] = [-1e308, 1e308]
    assert issues(config) == {"/tuners/1/bounds": "the range high - low is not finite"}


def test_bounds_of_a_non_physical_magnitude_are_refused_where_no_range_is_declared(config):
    # Q_nom (W) starts at 45 kW and declares no min or max: at most 1e9 times that.
    config["tuners"][1]["bounds"] = [-1e307, 1e307]
    got = issues(config)
    assert set(got) == {"/tuners/1/bounds/0", "/tuners/1/bounds/1"}
    assert "-1e+307 is not a physical value of 'Q_nom'" in got["/tuners/1/bounds/0"]
    assert "declares no min for it" in got["/tuners/1/bounds/0"]
    assert "declares no max for it" in got["/tuners/1/bounds/1"]
    config["tuners"][1]["bounds"] = [1e3, 1e13]  # a heat flow of 10 TW: still a magnitude
    assert len(load_calibration(config).tuners) == 4


def test_bounds_outside_the_declared_range_are_refused(config):
    # The bundled models declare no range of a parameter: the reheater's description with
    # V_flow_max declared within [4e-4, 9e-4] m3/s.
    import dataclasses

    from assessment.fmi.fmu_description import describe_model
    from assessment.measured.calibration_config import _declared_range_issues

    info = describe_model(load_calibration(config).fmu_path)
    declared = tuple(
        dataclasses.replace(v, min="0.0004", max="0.0009") if v.name == "V_flow_max" else v
        for v in info.variables
    )
    info = dataclasses.replace(info, variables=declared)
    tuner = {"name": "V_flow_max", "bounds": [3e-4, 1e-3]}
    got = _declared_range_issues(0, tuner, 3e-4, 1e-3, info)
    assert [i.pointer for i in got] == ["/tuners/0/bounds", "/tuners/0/bounds"]
    assert "outside the min 0.0004" in got[0].message and "'V_flow_max'" in got[0].message
    assert "outside the max 0.0009" in got[1].message
    assert _declared_range_issues(0, tuner, 5e-4, 8e-4, info) == []


def test_a_tuner_given_twice_is_refused_at_the_second(config):
    config["tuners"] += [copy.deepcopy(config["tuners"][0]) for _ in range(3)]
    got = issues(config)
    assert set(got) == {"/tuners/4/name", "/tuners/5/name", "/tuners/6/name"}
    assert got["/tuners/4/name"] == "'V_flow_max' is a tuner already (/tuners/0)"


def test_a_validation_interval_past_the_trends_end_is_refused_at_its_start(config):
    config["validation"] = {"start": 1e6, "stop": 2e6}
    (pointer,) = issues(config)
    assert pointer == "/validation/start"


def test_a_warmup_longer_than_every_interval_is_refused_at_warmup(config):
    config["warmup"] = 1e12
    got = issues(config)
    assert set(got) == {"/warmup"} and "nothing would be scored" in got["/warmup"]


def test_max_evaluations_has_a_stated_maximum(config):
    assert calibration_schema()["properties"]["max_evaluations"]["maximum"] == 20000
    config["max_evaluations"] = 10**9
    assert set(issues(config)) == {"/max_evaluations"}


def test_a_number_that_is_not_finite_is_named_at_its_pointer(config):
    config["step"] = float("nan")
    config["goals"][0]["weight"] = float("inf")
    got = issues(config)
    assert {"/step", "/goals/0/weight"} <= set(got)
    assert got["/step"] == "nan is not a finite number"


def test_a_variable_of_the_wrong_kind_is_named_with_its_article(config):
    config["inputs"]["T_air_out"] = "pump"
    assert issues(config) == {"/inputs/T_air_out": "'T_air_out' is an output, not an input"}
    config["inputs"].pop("T_air_out")
    config["tuners"][0]["name"] = "T_air_in"
    assert issues(config)["/tuners/0/name"] == "'T_air_in' is an input, not a parameter"
