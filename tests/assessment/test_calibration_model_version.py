"""A model version in an assessment config: calibrated parameter values under
``system.parameters`` are checked against the model description, applied as FMU start values
and kept in results.json with the version's label."""

from __future__ import annotations

import json
import zipfile

import pytest

from assessment import cli, pipeline
from assessment.config.loading import load_config
from assessment.errors import ConfigError
from assessment.fmi.fmu_description import describe_model
from tests.assessment.conftest import fopdt_loop


@pytest.fixture(scope="module")
def ranged_fopdt(tmp_path_factory, fopdt_fmu):
    """The bundled FOPDT FMU whose gain K declares min 0.1 and max 5."""
    path = tmp_path_factory.mktemp("ranged") / "fopdt_ranged.fmu"
    with zipfile.ZipFile(fopdt_fmu) as zin, zipfile.ZipFile(path, "w") as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name == "modelDescription.xml":
                text = data.decode()
                old = '<Real unit="K/%" start="1.0"/>'
                assert text.count(old) == 1
                data = text.replace(
                    old, '<Real unit="K/%" start="1.0" min="0.1" max="5"/>'
                ).encode()
            zout.writestr(name, data)
    return path


def issues_of(config: dict) -> list[tuple[str, str]]:
    with pytest.raises(ConfigError) as info:
        load_config(config)
    return [(i.pointer, i.message) for i in info.value.issues]


def test_the_model_description_declares_the_range(ranged_fopdt):
    k = describe_model(ranged_fopdt).variable("K")
    assert (k.min, k.max) == ("0.1", "5")


@pytest.mark.parametrize("value", [0.05, 5.5])
def test_a_parameter_outside_its_declared_range_is_named(ranged_fopdt, value):
    config = fopdt_loop(ranged_fopdt)
    config["system"]["parameters"]["K"] = value
    ((pointer, message),) = issues_of(config)
    assert pointer == "/system/parameters/K"
    assert f"'K' = {value:g} lies outside [0.1, 5]" in message


def test_a_parameter_at_its_bounds_is_accepted(ranged_fopdt):
    for value in (0.1, 5.0):
        config = fopdt_loop(ranged_fopdt)
        config["system"]["parameters"]["K"] = value
        assert load_config(config).system.parameters["K"] == value


def test_an_unknown_parameter_is_named(fopdt_fmu):
    config = fopdt_loop(fopdt_fmu)
    config["system"]["parameters"]["K_typo"] = 1.0
    ((pointer, message),) = issues_of(config)
    assert pointer == "/system/parameters/K_typo" and "K_typo" in message


def test_an_input_under_parameters_is_named(fopdt_fmu):
    config = fopdt_loop(fopdt_fmu)
    config["system"]["parameters"]["u"] = 1.0
    ((pointer, message),) = issues_of(config)
    assert pointer == "/system/parameters/u" and "'u'" in message


def test_the_parameters_are_the_fmus_start_values(fopdt_fmu):
    # the plant's steady y = y_offset + K u + d: with the version's K and y_offset the
    # open-loop steady state of the scenario start moves by hand-computable amounts
    config = fopdt_loop(fopdt_fmu)
    config["system"]["parameters"].update({"K": 0.8, "y_offset": 280.0})
    planned = pipeline.plan(config)
    scenario = planned["scenarios"][0]
    result = pipeline.run_tested(planned["config"], scenario)
    start = result["start"]
    d = scenario["parameters"]["d.value"]
    assert start["y"] == pytest.approx(280.0 + 0.8 * start["u"] + d, abs=0.02)


@pytest.mark.slow
def test_results_json_keeps_the_parameters_and_the_version_label(fopdt_fmu, tmp_path):
    config = fopdt_loop(fopdt_fmu)
    config["doe"]["n_scenarios"] = 1
    config["system"]["parameters"]["K"] = 0.55
    config["system"]["model_version"] = "site A reheater, calibrated 2026-10-26"
    path = tmp_path / "config.json"
    path.write_text(json.dumps(config), encoding="utf-8")
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert code == cli.EXIT_OK
    system = json.loads((tmp_path / "out" / "results.json").read_text())["config"]["system"]
    assert system["parameters"] == {"K": 0.55, "T": 120.0, "L": 20.0, "y_offset": 288.15}
    assert system["model_version"] == "site A reheater, calibrated 2026-10-26"


def test_a_version_label_must_not_be_empty(fopdt_fmu):
    config = fopdt_loop(fopdt_fmu)
    config["system"]["model_version"] = ""
    assert [p for p, _ in issues_of(config)] == ["/system/model_version"]
