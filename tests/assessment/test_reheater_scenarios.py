"""The paper's own scenarios on the bundled reheater system types: feasible, and start-saturated
where the initial setpoint is out of the plant's reach (section 3.1, Fig. 4, 5 and 8)."""

from __future__ import annotations

import pytest

from assessment.config.loading import load_config
from assessment.loop.scenario import PreparedScenario


def _scenario(system: str, initial: float, final: float, variable: str, value: float):
    """One scenario of a bundled system type: a setpoint step and one constant input."""
    cfg = load_config(
        {
            "system": system,
            "controller": {"type": "pid", "kp": 1.2, "ti": 130.0},
            "doe": {
                "n_scenarios": 1,
                "setpoint": {"function": "step", "initial": initial, "final": final},
                "disturbances": [{"variable": variable, "function": "constant", "value": value}],
            },
        }
    )
    return PreparedScenario(cfg, {})


def test_fig_8_scenario_is_kept_and_starts_at_the_minimum_pump_speed():
    """291.5 -> 297 K with the air at 291.55 K: no heater holds an outlet below its inlet, so
    the scenario starts at the steady state of the pump at 0 %, and 297 K is reachable."""
    p = _scenario("reheater-pump-loop", 291.5, 297.0, "T_air_in", 291.55)
    assert p.infeasible is None
    assert p.start_saturated
    assert p.start.u == 0.0
    assert p.start.y > 291.55  # the heater adds heat even at its lowest output
    assert p.start.y_span[1] > 297.0


@pytest.mark.parametrize(
    ("system", "initial", "final", "variable", "value"),
    [
        ("reheater-pump-loop", 292.15, 297.55, "T_air_in", 289.15),  # Fig. 4
        ("reheater-valve-loop", 295.5, 300.5, "T_supply", 333.15),  # Fig. 5
    ],
)
def test_measured_step_tests_are_feasible_from_a_steady_start(
    system, initial, final, variable, value
):
    p = _scenario(system, initial, final, variable, value)
    assert p.infeasible is None
    assert not p.start_saturated
    assert 0.0 < p.start.u < 100.0
    assert p.start.y == pytest.approx(initial, abs=1e-3)
