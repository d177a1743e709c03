"""System types and examples: valid against the config schema, and naming variables that the
models really have, with the right causality."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import pytest

from models.registry import SYSTEM_TYPES, list_system_types, system_type
from models.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = json.loads((ROOT / "assessment" / "config" / "schema" / "config.schema.json").read_text())
PID = {"type": "pid", "kp": 2.0, "ti": 100.0}
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        # a signal of another function replaces the system type's, as the config loader does
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        if both and value.get("function") == out[key].get("function"):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _validator():
    return jsonschema.Draft202012Validator(SCHEMA)


@pytest.mark.parametrize("name", list(SYSTEM_TYPES))
def test_system_type_with_a_pid_is_a_valid_config(name):
    config = _merge(system_type(name), {"controller": PID})
    errors = [e.message for e in _validator().iter_errors(config)]
    assert errors == []


@pytest.mark.parametrize("name", list(SYSTEM_TYPES))
def test_system_type_names_real_variables(name):
    preset = system_type(name)
    system = preset["system"]
    spec = load_spec(system["model"])
    kind = {v.name: v.causality for v in spec.variables}
    assert kind[system["y"]] == "output"
    assert kind[system["u"]] == "input"
    for var in system["inputs"]:
        assert kind[var] == "input", var
    for var in system["parameters"]:
        assert kind[var] == "parameter", var
    for var in system["outputs"]:
        assert var in kind, var
    for d in preset["doe"]["disturbances"]:
        assert kind[d["variable"]] == "input"
    # a disturbance is not also held constant
    assert not set(system["inputs"]) & {d["variable"] for d in preset["doe"]["disturbances"]}


def test_system_type_is_a_fresh_copy():
    a = system_type("fopdt")
    a["system"]["parameters"]["K"] = 99.0
    assert system_type("fopdt")["system"]["parameters"]["K"] == 0.5


def test_unknown_system_type_is_a_key_error():
    with pytest.raises(KeyError):
        system_type("boiler")


def test_listing():
    listed = list_system_types()
    names = [t["name"] for t in listed]
    assert {"reheater-pump-loop", "reheater-valve-loop", "room-radiator", "fopdt"} <= set(names)
    for t in listed:
        assert t["title"] and t["description"] and t["model"]


def test_reheater_types_follow_the_paper():
    """Section 3.3: 3600 s, the step at the 1800 s initialization; Table 3's ranges."""
    pump = system_type("reheater-pump-loop")
    assert pump["simulation"]["time"] == 3600.0
    assert pump["simulation"]["initialization_time"] == 1800.0
    assert pump["doe"]["setpoint"]["initial"] == {"min": 290.0, "max": 298.0}
    assert pump["doe"]["setpoint"]["final"] == {"min": 290.0, "max": 298.0}
    assert pump["doe"]["disturbances"][0]["variable"] == "T_air_in"
    assert pump["doe"]["disturbances"][0]["value"] == {"min": 285.0, "max": 295.0}
    assert pump["system"]["inputs"]["V_air"] == pytest.approx(7500.0 / 3600.0)
    # each loop assessed with the other one held by the model's own controller
    assert pump["system"]["parameters"]["valve_control"] == 1
    assert system_type("reheater-valve-loop")["system"]["parameters"]["pump_control"] == 1


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_is_a_valid_config_over_its_system_type(path):
    raw = json.loads(path.read_text())
    system = raw["system"]
    name = system if isinstance(system, str) else system["type"]
    user = dict(raw, system={"type": name} if isinstance(system, str) else system)
    merged = _merge(system_type(name), user)
    errors = [e.message for e in _validator().iter_errors(merged)]
    assert errors == []


def test_paper_examples_use_the_tested_parameters_of_table_4a():
    pump = json.loads((ROOT / "examples" / "reheater-pump-loop.json").read_text())
    valve = json.loads((ROOT / "examples" / "reheater-valve-loop.json").read_text())
    assert (pump["controller"]["kp"], pump["controller"]["ti"]) == (1.2, 130.0)
    assert (valve["controller"]["kp"], valve["controller"]["ti"]) == (1.5, 850.0)
    for cfg in (pump, valve):
        assert cfg["doe"]["method"] == "lhs"
        assert cfg["simulation"]["time"] == 3600.0
        assert cfg["simulation"]["initialization_time"] == 1800.0


@pytest.mark.parametrize("name", ["fopdt", "reheater", "room"])
def test_model_readme_documents_every_input_output_and_parameter(name):
    text = (ROOT / "models" / name / "README.md").read_text()
    for v in load_spec(name).variables:
        if v.causality in ("input", "output", "parameter"):
            assert f"`{v.name}`" in text, v.name
