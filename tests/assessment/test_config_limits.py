"""Configs that would crash or overwhelm the engine are refused with the field named: numbers
that are not finite, documents too deep or too large, runs too long or too large."""

from __future__ import annotations

import pytest

from assessment.config import cost, jsonguard
from assessment.config.loading import load_config
from assessment.errors import ConfigError
from tests.assessment.configs import fopdt_config


def issues_of(source) -> list[tuple[str, str]]:
    with pytest.raises(ConfigError) as caught:
        load_config(source)
    return [(i.pointer, i.message) for i in caught.value.issues]


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_a_number_that_is_not_finite_is_refused_at_its_field(literal):
    text = '{"name": "x", "simulation": {"time": ' + literal + "}}"
    assert issues_of(text) == [("/simulation/time", f"must be a finite number, not {literal}")]


def test_a_nan_setpoint_in_a_dict_is_refused_at_its_field():
    config = fopdt_config()
    config["doe"]["setpoint"]["initial"] = float("nan")
    config["simulation"]["reference"]["kp"] = [0.1, float("inf")]
    assert issues_of(config) == [
        ("/doe/setpoint/initial", "must be a finite number, not nan"),
        ("/simulation/reference/kp/1", "must be a finite number, not inf"),
    ]


def test_json_nested_5000_deep_is_refused_before_parsing():
    text = '{"a":' * 5000 + "1" + "}" * 5000
    assert issues_of(text) == [("", "the config nests objects and arrays deeper than 32 levels")]


def test_a_dict_nested_5000_deep_is_refused_without_recursion():
    config: dict = {}
    node = config
    for _ in range(5000):
        node["a"] = {}
        node = node["a"]
    assert issues_of(config) == [("", "the config nests deeper than 32 levels")]


def test_a_document_over_the_size_limit_is_refused(monkeypatch):
    monkeypatch.setenv("LOOPCHECK_CONFIG_MAX_KB", "1")
    assert issues_of('{"name": "' + "x" * 2000 + '"}') == [("", "the config is larger than 1 kB")]


def test_brackets_inside_strings_do_not_count_as_depth():
    assert jsonguard.parse('{"name": "' + "[" * 100 + '"}') == {"name": "[" * 100}


def test_a_step_of_a_nanosecond_is_refused_by_the_steps_per_simulation():
    config = fopdt_config()
    config["simulation"]["step"] = 1e-9
    [(pointer, message)] = issues_of(config)
    assert pointer == "/simulation/step"
    assert message.startswith("/simulation/time 900 s / /simulation/step 1e-09 s = 9e+11 steps")


def test_the_whole_cost_names_every_field_it_multiplies(monkeypatch):
    monkeypatch.setenv("LOOPCHECK_MAX_SIMULATED_STEPS", "1e6")
    config = fopdt_config(4, evaluations=30)  # 900 steps x (30 + 2) x 4 = 115,200 steps
    assert cost.estimate(load_config(config).to_dict())["steps"] == 900 * 32 * 4
    config["doe"]["n_scenarios"] = 40  # 1,152,000 steps
    [(pointer, message)] = issues_of(config)
    assert pointer == "/simulation"
    assert "about 1.15e+06 steps" in message
    for field in ("/simulation/time", "/simulation/step", "max_evaluations 30", "n_scenarios 40"):
        assert field in message
