"""Model exchange by the FMI state machine, against test FMUs built from our C
(tests/fmus) that check it as the FMI Reference-FMUs do: an illegal call returns an error and
logs "Illegal call sequence"."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from assessment import pipeline
from assessment.errors import SimulationError
from assessment.fmi import fmu
from assessment.fmi.bound import BoundFmu
from assessment.loop import cosim

VERSIONS = ("2.0", "3.0")


def opened(path, **kw) -> fmu.FmuSystem:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fmu.open_system(path, fmi_type="me", **kw)


def bound(system: fmu.FmuSystem) -> BoundFmu:
    """The loop's port onto a test FMU: y and u."""
    return system.bind(y="y", u="u")


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.slow
def test_the_test_fmus_refuse_a_call_outside_its_mode(built_fmu, version):
    system = opened(built_fmu("feedthrough", version))
    system.initialize()  # continuous-time mode now
    prefix = "fmi2" if version == "2.0" else "fmi3"
    inst = system._inst
    with pytest.raises(Exception):  # noqa: B017 - fmpy's FMICallException
        inst.fmu.enterContinuousTimeMode()  # only from event mode
    said = " ".join(m.message for m in system.log_messages())
    assert f"{prefix}EnterContinuousTimeMode: Illegal call sequence" in said
    with pytest.raises(Exception):  # noqa: B017 - the instance failed: only a reset helps
        inst.fmu.setTime(1.0)
    system.initialize()  # the reset between runs brings it back
    assert system.get_value("y") == 290.0


@pytest.mark.parametrize("version", VERSIONS)
def test_a_model_without_continuous_states_runs_as_model_exchange(built_fmu, version):
    system = opened(built_fmu("feedthrough", version))
    u = np.where(np.arange(31) < 10, 20.0, 70.0)
    traj = cosim.run_open_loop(bound(system), u=u, t0=0.0, n_steps=30, h=1.0, inputs={"d": 0.5})
    # y = y_offset + K u + d, with u of the step before each sample (held over the step)
    expected = 290.0 + 0.1 * np.concatenate([[u[0]], u[:-1]]) + 0.5
    np.testing.assert_allclose(traj.y, expected, rtol=0, atol=1e-12)


def stages_expected(t: np.ndarray) -> np.ndarray:
    """The stages model from x = 0 with u = 100 % from t = 0 (K = 0.1, T = 60, loss 1,
    x_switch 5): x = 10 (1 - e^(-t/T)) until it reaches 5 at t1 = T ln 2, then
    x = 9 - 4 e^(-(t - t1)/T); y holds x of the last sample (every 2.5 s)."""
    t1 = 60.0 * math.log(2.0)
    sample = np.floor(t / 2.5 + 1e-9) * 2.5
    x = np.where(
        sample < t1, 10.0 * (1 - np.exp(-sample / 60.0)), 9.0 - 4.0 * np.exp(-(sample - t1) / 60.0)
    )
    return 290.0 + x


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.slow
def test_state_and_time_events_are_handled_in_event_mode(built_fmu, version):
    system = opened(built_fmu("stages", version))
    traj = cosim.run_open_loop(
        bound(system), u=100.0, t0=0.0, n_steps=120, h=1.0, inputs={}, record=["events", "stage"]
    )
    # The run initialises with u = 100 % steady: start from x = 0 instead.
    system2 = opened(built_fmu("stages", version), parameters={"steady_start": 0.0})
    traj = cosim.run_open_loop(
        bound(system2), u=100.0, t0=0.0, n_steps=120, h=1.0, record=["events"]
    )
    np.testing.assert_allclose(traj.y, stages_expected(traj.t), rtol=1e-6)
    # 48 samples (2.5 .. 120 s) and one switch of the stage
    assert traj.outputs["events"][-1] == 49


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.slow
def test_a_refused_derivative_evaluation_passes_with_a_shorter_step(built_fmu, version):
    system = opened(built_fmu("medium", version))
    u = np.where(np.arange(101) < 10, 0.0, 100.0)
    traj = cosim.run_open_loop(bound(system), u=u, t0=0.0, n_steps=100, h=1.0)
    # tau dp/dt = p_eq - p: from 3 bar towards 1 bar with tau = 20 s once u = 100 % at 10 s
    t = traj.t
    expected = np.where(t <= 10, 3.0, 1.0 + 2.0 * np.exp(-(t - 10) / 20.0))
    np.testing.assert_allclose(traj.y, expected, rtol=2e-5)
    assert system._me.recovered > 0  # the FMU did refuse long trial steps


def test_solver_messages_are_counted_in_the_failure_not_printed(built_fmu, capfd):
    # dp_max this small: no step is short enough, CVode gives up
    system = opened(built_fmu("medium"), parameters={"dp_max": 0.5})
    u = np.where(np.arange(21) < 10, 0.0, 100.0)
    with pytest.raises(SimulationError) as err:
        cosim.run_open_loop(bound(system), u=u, t0=0.0, n_steps=20, h=1.0)
    text = str(err.value)
    assert "reading the derivatives returned ERROR" in text
    assert "the solver (CVode) reported 1 message, at t = 10 s" in text
    assert "the medium's property iteration" in text  # the FMU's own words
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("version", VERSIONS)
def test_a_scenario_on_a_stateless_model_exchange_fmu_is_assessed(built_fmu, version):
    config = {
        "name": "feedthrough",
        "system": {"fmu": str(built_fmu("feedthrough", version)), "y": "y", "u": "u",
                   "fmi_type": "me"},
        "controller": {"type": "pid", "kp": 2.0, "ti": 5.0},
        "doe": {
            "n_scenarios": 1,
            "seed": 3,
            "setpoint": {"function": "step", "initial": {"min": 292, "max": 294},
                         "final": {"min": 295, "max": 297}},
        },
        "simulation": {"time": 300.0, "initialization_time": 100.0, "step": 1.0,
                       "reference": {"max_evaluations": 10}},
    }  # fmt: skip
    planned = pipeline.plan(config)
    result = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    assert result["status"] == "ok", result["error"]
    # steady at r0: u = (r0 - 290) / 0.1 %
    r0 = planned["scenarios"][0]["parameters"]["setpoint.initial"]
    assert result["start"]["u"] == pytest.approx((r0 - 290.0) / 0.1, rel=1e-6)
    assert result["eta"] is not None and 0 < result["eta"] <= 1.0 + 1e-9


def overwrite_me(built_fmu, version, **system) -> dict:
    return {
        "name": "overwrite as model exchange",
        "system": {"fmu": str(built_fmu("overwrite", version)), "y": "y", "u": "u_ove",
                   "fmi_type": "me", **system},
        "controller": {"type": "pid", "kp": 5.0, "ti": 200.0},
        "doe": {
            "n_scenarios": 1,
            "seed": 3,
            "setpoint": {"function": "step", "initial": {"min": 292, "max": 294},
                         "final": {"min": 295, "max": 297}},
        },
        "simulation": {"time": 600.0, "initialization_time": 300.0, "step": 1.0,
                       "reference": {"max_evaluations": 10}},
    }  # fmt: skip


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.slow
def test_a_boolean_input_is_set_in_event_mode(built_fmu, version):
    # The test models refuse a discrete input in continuous-time mode, as the standard says.
    config = overwrite_me(built_fmu, version, inputs={"u_ove_activate": True})
    planned = pipeline.plan(config)
    result = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    assert result["status"] == "ok", result["error"]
    r0 = planned["scenarios"][0]["parameters"]["setpoint.initial"]
    assert result["start"]["u"] == pytest.approx((r0 - 288.15) / 0.2, rel=1e-6)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.slow
def test_a_boolean_input_switched_in_the_window_takes_an_event(built_fmu, version):
    # Released at 450 s: the actuator falls back to u_int = 0 % and y decays to 288.15 K.
    config = overwrite_me(built_fmu, version)
    config["doe"]["disturbances"] = [
        {"variable": "u_ove_activate", "function": "step", "initial": 1, "final": 0, "time": 450}
    ]
    planned = pipeline.plan(config)
    result = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    assert result["status"] == "ok", result["error"]
    t, y = result["tested"]["trajectory"]["t"], result["tested"]["trajectory"]["y"]
    at = y[t.index(450.0)]
    assert y[-1] == pytest.approx(288.15 + (at - 288.15) * math.exp(-150 / 120), rel=1e-6)
