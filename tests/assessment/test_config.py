"""Config loading: every error with its JSON pointer, defaults from the schema, paths, merging."""

import json

import pytest

from assessment.config.loading import deep_merge, fill_defaults, load_config, schema
from assessment.errors import ConfigError


@pytest.fixture
def fmu_file(tmp_path):
    path = tmp_path / "plant.fmu"
    path.write_bytes(b"placeholder: existence is all these tests need")
    return path


@pytest.fixture
def base(fmu_file):
    return {
        "system": {"fmu": str(fmu_file), "y": "y", "u": "u"},
        "controller": {"type": "pid", "kp": 1.2, "ti": 130},
        "doe": {
            "n_scenarios": 8,
            "setpoint": {
                "function": "step",
                "initial": {"min": 290, "max": 298},
                "final": {"min": 290, "max": 298},
            },
            "disturbances": [
                {"variable": "z", "function": "constant", "value": {"min": 285, "max": 295}}
            ],
        },
    }


def load(cfg, **kw):
    return load_config(cfg, check_model=False, **kw)


def pointers(cfg) -> dict[str, str]:
    with pytest.raises(ConfigError) as info:
        load(cfg)
    out: dict[str, str] = {}
    for i in info.value.issues:
        out[i.pointer] = (out.get(i.pointer, "") + " | " + i.message).strip(" |")
    return out


def test_defaults_come_from_the_schema_and_are_written_back(base):
    cfg = load(base)
    data = cfg.to_dict()
    assert data["simulation"] == {
        "time": 3600.0,
        "initialization_time": 1800.0,
        "step": 1.0,
        "reference": {
            "kp": [0.1, 50.0],
            "ti": [10.0, 2000.0],
            "td": [0.0, 100.0],
            "method": "auto",
            "max_evaluations": 130,
            "stall_windows": 15,
            "seed": None,
        },
    }
    assert data["controller"] == {
        "type": "pid",
        "kp": 1.2,
        "ti": 130,
        "td": 0.0,
        "u_min": 0.0,
        "u_max": 100.0,
        "action": "direct",
        "anti_windup": "clamping",
        "tracking_time": None,
        "derivative_filter": 10.0,
        "sample_time": None,
    }
    assert data["kpi"]["index"] == "itae" and data["kpi"]["worst_cases"] == {
        "count": 5,
        "eta_below": None,
    }
    assert data["doe"]["method"] == "lhs" and data["doe"]["seed"] == 0
    # the complete config loads again to the same thing
    assert load(data).to_dict() == data


def test_typed_objects(base):
    cfg = load(base)
    assert cfg.pid().kp == 1.2 and cfg.pid().ti == 130.0
    assert cfg.simulation.n_steps == 3600 and cfg.simulation.n_init == 1800
    assert cfg.simulation.reference.seed == 0  # null seed: the DOE seed
    assert cfg.doe.disturbances[0].variable == "z"
    ref = cfg.reference_pid(10.0, 300.0, 0.0)
    assert (ref.kp, ref.ti, ref.u_max, ref.action) == (10.0, 300.0, 100.0, "direct")


def test_every_schema_error_is_reported_with_its_pointer(base):
    base["doe"]["n_scenarios"] = 0
    base["doe"]["method"] = "lhc"
    base["controller"]["kp"] = "fast"
    base["controller"]["colour"] = "red"
    del base["controller"]["ti"]
    base["simulation"] = {"step": -1}
    issues = pointers(base)
    assert "at least 1" in issues["/doe/n_scenarios"]
    assert "'lhs'" in issues["/doe/method"]  # a close match is offered
    assert "number" in issues["/controller/kp"]
    assert "unknown key 'colour'" in issues["/controller/colour"]
    assert "required" in issues["/controller/ti"]
    assert "greater than 0" in issues["/simulation/step"]


def test_a_range_with_min_above_max_names_the_parameter(base):
    base["doe"]["setpoint"]["initial"] = {"min": 298, "max": 290}
    assert "/doe/setpoint/initial" in pointers(base)


def test_cross_field_errors(base):
    base["simulation"] = {
        "time": 1000,
        "initialization_time": 1000,
        "step": 3,
        "reference": {"kp": [5, 1], "ti": [0, 10]},
    }
    base["controller"].update(u_min=100, u_max=0)
    base["doe"]["disturbances"].append({"variable": "z", "function": "constant", "value": 1})
    issues = pointers(base)
    assert "less than the simulation time" in issues["/simulation/initialization_time"]
    assert "whole number of communication steps" in issues["/simulation/time"]
    assert "exceeds upper bound" in issues["/simulation/reference/kp"]
    assert "greater than 0" in issues["/simulation/reference/ti"]
    assert "/controller/u_max" in issues
    assert "already driven" in issues["/doe/disturbances/1/variable"]


def test_missing_fmu_file_is_named(base, tmp_path):
    base["system"]["fmu"] = str(tmp_path / "nowhere.fmu")
    assert "nowhere.fmu does not exist" in pointers(base)["/system/fmu"]


def test_relative_paths_resolve_against_the_config_file(base, fmu_file, tmp_path):
    base["system"]["fmu"] = "plant.fmu"
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(base))
    cfg = load(path)
    assert cfg.system.fmu_path == fmu_file.resolve()
    assert cfg.to_dict()["system"]["fmu"] == str(fmu_file.resolve())


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"system": ')
    with pytest.raises(ConfigError, match="line 1"):
        load(bad)
    arr = tmp_path / "arr.json"
    arr.write_text("[1, 2]")
    with pytest.raises(ConfigError, match="JSON object"):
        load(arr)


def test_fill_defaults_follows_the_branch_of_the_controller_type():
    data = fill_defaults(
        {
            "controller": {"type": "external"},
            "system": "x",
            "doe": {"setpoint": {"function": "constant", "value": 1}},
        }
    )
    assert data["controller"]["step_timeout"] == 30.0
    assert "anti_windup" not in data["controller"]
    assert data["doe"]["setpoint"] == {"function": "constant", "value": 1}


def test_deep_merge_objects_merge_lists_replace():
    assert deep_merge({"a": {"b": 1, "c": [1]}, "d": 1}, {"a": {"c": [2]}, "e": 2}) == {
        "a": {"b": 1, "c": [2]},
        "d": 1,
        "e": 2,
    }


def test_schema_is_draft_2020_12():
    assert schema()["$schema"].endswith("2020-12/schema")


@pytest.mark.parametrize(
    "key, value, pointer, words",
    [
        ("fmi_typ", "cs", "/system/fmi_typ", "unknown key 'fmi_typ' (did you mean 'fmi_type'?)"),
        ("u_scale", -1, "/system/u_scale", "must be greater than 0, not -1"),
        ("inputs", {"d": "on"}, "/system/inputs/d", 'must be a number or true or false, not "on"'),
    ],
)
def test_an_error_inside_system_names_its_key_not_the_whole_object(
    fopdt_config, key, value, pointer, words
):
    fopdt_config["system"][key] = value
    with pytest.raises(ConfigError) as e:
        load_config(fopdt_config)
    assert [(i.pointer, i.message) for i in e.value.issues] == [(pointer, words)]


def test_a_system_of_another_type_still_says_what_it_must_be(fopdt_config):
    fopdt_config["system"] = 3
    with pytest.raises(ConfigError) as e:
        load_config(fopdt_config)
    assert e.value.issues[0].pointer == "/system" and "not 3" in e.value.issues[0].message
