"""Starting values from a model description and the warning for ranges far from them,
against values read by hand off the variable lists below."""

from __future__ import annotations

from assessment.config import proposals

ROOM = [
    {"name": "valve_position", "causality": "input", "unit": "%", "start": "30.0"},
    {"name": "T_out", "causality": "input", "unit": "K", "start": "273.15"},
    {"name": "T_supply", "causality": "input", "unit": "K", "start": "333.15"},
    {"name": "T_room", "causality": "output", "unit": "K", "start": None},
    {"name": "T_start", "causality": "parameter", "unit": "K", "start": "293.15"},
    {"name": "T_rad_in_nom", "causality": "parameter", "unit": "K", "start": "348.15"},
    {"name": "T_room_nom", "causality": "parameter", "unit": "K", "start": "293.15"},
]


def test_an_output_without_start_takes_the_value_of_its_namesake_in_its_unit():
    t = proposals.typical(ROOM, "T_room")
    assert (t.value, t.unit, t.source) == (293.15, "K", "T_room_nom")


def test_a_variable_with_a_start_value_is_its_own_typical_value():
    assert proposals.typical(ROOM, "T_out").value == 273.15


def test_nothing_known_gives_none():
    assert proposals.typical([{"name": "y", "causality": "output"}], "y") is None
    assert proposals.typical(ROOM, "missing") is None


def test_setpoint_steps_a_few_kelvin_up_from_the_typical_temperature():
    assert proposals.setpoint(ROOM, "T_room") == {
        "function": "step",
        "initial": 293.15,
        "final": {"min": 294.15, "max": 296.15},
    }


def test_a_setpoint_of_0_to_2_on_a_room_in_kelvin_is_far_at_each_value():
    config = {
        "system": {"y": "T_room"},
        "doe": {"setpoint": {"function": "step", "initial": 0.0, "final": {"min": 1, "max": 2}}},
    }
    far = proposals.far_ranges(config, ROOM)
    assert [p for p, _ in far] == [
        "/doe/setpoint/initial",
        "/doe/setpoint/final/min",
        "/doe/setpoint/final/max",
    ]
    assert "293.15 K" in far[0][1] and "T_room_nom" in far[0][1]


def test_ranges_near_the_typical_values_raise_nothing_and_times_are_not_levels():
    config = {
        "system": {"y": "T_room"},
        "doe": {
            "setpoint": {"function": "step", "initial": 293.0, "final": {"min": 294, "max": 298}},
            "disturbances": [
                {"variable": "T_out", "function": "ramp", "value": 270.0, "duration": 3600},
            ],
        },
    }
    assert proposals.far_ranges(config, ROOM) == []
