"""The bundled controller FMU ``pid`` on its own: validation, the model description, sequences
of u computed by hand, limits and anti-windup, state and reset, errors."""

from __future__ import annotations

import shutil

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Model
from fmpy.validation import validate_fmu

import models
from models.spec import load_spec, model_names

from .conftest import Slave

VERSIONS = ("2.0", "3.0")


@pytest.fixture(scope="module")
def pid_fmus():
    return {v: models.fmu_path("pid", fmi_version=v) for v in VERSIONS}


@pytest.fixture(params=VERSIONS)
def pid(request, pid_fmus):
    s = Slave(pid_fmus[request.param])
    yield s
    s.free()


def run(s: Slave, inputs: list[dict[str, float]], h: float = 1.0) -> list[float]:
    """Per sample: set the inputs, read u (before the step), step. Returns the u sequence."""
    out = []
    for values in inputs:
        s.set(**values)
        out.append(s.get("u")[0])
        s.step(h)
    return out


@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_passes_validation(pid_fmus, version):
    assert validate_fmu(str(pid_fmus[version])) == []


@pytest.mark.parametrize("version", VERSIONS)
def test_description_declares_a_co_simulation_controller_with_direct_feedthrough(pid_fmus, version):
    md = read_model_description(str(pid_fmus[version]))
    assert md.modelExchange is None and md.coSimulation is not None
    assert not md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.numberOfContinuousStates == 0
    (output,) = md.outputs
    assert output.variable.name == "u"
    assert sorted(v.name for v in output.dependencies) == ["r", "y", "z"]
    got = {v.name: v.valueReference for v in md.modelVariables}
    assert got == {v.name: v.vr for v in load_spec("pid").variables}
    assert {v.name: v.variability for v in md.modelVariables}["I"] == "discrete"


def test_the_library_lists_it_as_a_controller_apart_from_the_systems():
    assert model_names("controller") == ["pid"]
    assert "pid" not in model_names()
    assert "pid" not in {m["name"] for m in models.list_models()}
    listed = {m["name"]: m["kind"] for m in models.list_models(None)}
    assert listed["pid"] == "controller" and listed["fopdt"] == "system"


def test_a_hand_computed_pi_sequence_with_clamping(pid):
    """Xp = 20 K -> Kp = 5 %/K; Tn = 50 s, Ts = 1 s -> ci = 0.1 %/K; I0 = 30 - 5 * 2 = 20."""
    pid.init(parameters={"Xp": 20.0, "Tn": 50.0, "u_start": 30.0}, inputs={"r": 300.0, "y": 298.0})
    u = run(
        pid,
        [
            {"r": 300.0, "y": 298.0},  # e 2: u = 10 + 20; I -> 20.2
            {"r": 302.0, "y": 298.5},  # e 3.5: u = 17.5 + 20.2; I -> 20.55
            {"r": 302.0, "y": 299.0},  # e 3: u = 15 + 20.55; I -> 20.85
            {"r": 302.0, "y": 310.0},  # e -8: v = -40 + 20.85 < 0 -> u = 0; I held
            {"r": 302.0, "y": 301.0},  # e 1: u = 5 + 20.85; I -> 20.95
            {"r": 302.0, "y": 301.0},  # u = 5 + 20.95
        ],
    )
    assert u == pytest.approx([30.0, 37.7, 35.55, 0.0, 25.85, 25.95], rel=1e-13)
    assert pid.get("I")[0] == pytest.approx(21.05, rel=1e-13)


def test_the_output_follows_the_inputs_before_any_step(pid):
    pid.init(parameters={"Xp": 50.0, "Tn": 100.0, "u_start": 40.0}, inputs={"r": 295.0, "y": 295.0})
    assert pid.get("u") == [40.0]
    pid.set(r=296.0)
    assert pid.get("u") == pytest.approx([42.0])  # Kp = 2 %/K at once, no doStep
    pid.set(y=297.0)
    assert pid.get("u") == pytest.approx([38.0])


def test_the_initial_output_is_an_initial_unknown(pid_fmus):
    s = Slave(pid_fmus["2.0"])
    try:
        s.set(Xp=10.0, u_start=55.0)
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        s.set(r=300.0, y=290.0)
        assert s.get("u", "I") == pytest.approx([55.0, 55.0 - 100.0])
        s.fmu.exitInitializationMode()
        assert s.get("u") == pytest.approx([55.0])
    finally:
        s.free()


def test_the_derivative_acts_on_the_measurement_through_its_filter(pid):
    """Tn = 0 (P + D, the bias of the start held); Tv = 10 s, N = 10, Ts = 1 s ->
    ad = 10 / 20 = 0.5, bd = Kp Tv N / (Tv + N Ts) = 5 * 100 / 20 = 25 %/K."""
    pid.init(
        parameters={"Xp": 20.0, "Tn": 0.0, "Tv": 10.0, "u_start": 50.0},
        inputs={"r": 300.0, "y": 298.0},
    )
    u = run(pid, [{"y": 298.0}, {"y": 298.5}, {"y": 299.0}, {"y": 299.0}])
    bias = 50.0 - 5.0 * 2.0
    d = [0.0, -12.5, 0.5 * -12.5 - 12.5, 0.5 * (0.5 * -12.5 - 12.5)]
    p = [10.0, 7.5, 5.0, 5.0]
    assert u == pytest.approx([p[k] + bias + d[k] for k in range(4)], rel=1e-13)
    assert pid.get("I")[0] == bias  # no integral action: the bias stays


def test_back_calculation_pulls_the_integral_back_while_saturated(pid):
    """Kp = 5, ci = 0.1, bt = Ts / Tt = 0.1: I += 0.1 e + 0.1 (u - v)."""
    pid.init(
        parameters={"Xp": 20.0, "Tn": 50.0, "anti_windup": 2, "Tt": 10.0, "u_max": 60.0},
        inputs={"r": 300.0, "y": 300.0},
    )
    u = run(pid, [{"r": 310.0}, {"r": 310.0}])
    # I0 = 0; v0 = 50 -> u0 = 50, I1 = 1; v1 = 51 -> u1 = 51
    assert u == pytest.approx([50.0, 51.0])
    u = run(pid, [{"r": 320.0}])  # v = 100 + 2 = 102 -> u = 60; I = 2 + 2 + 0.1 (60 - 102)
    assert u == [60.0]
    assert pid.get("I")[0] == pytest.approx(2.0 + 2.0 - 4.2, rel=1e-13)


def test_without_anti_windup_the_integral_keeps_growing(pid):
    pid.init(
        parameters={"Xp": 20.0, "Tn": 50.0, "anti_windup": 0, "u_max": 60.0},
        inputs={"r": 300.0, "y": 300.0},
    )
    u = run(pid, [{"r": 320.0}] * 5)
    assert u == [60.0] * 5
    assert pid.get("I")[0] == pytest.approx(5 * 0.1 * 20.0)


def test_reverse_action_and_feed_forward(pid):
    """Reverse: e = y - r. The feed-forward K_z (z - z_start) acts on the change of z."""
    pid.init(
        parameters={"Xp": 25.0, "Tn": 0.0, "reverse_action": 1, "K_z": -2.0, "u_start": 50.0},
        inputs={"r": 296.0, "y": 296.0, "z": 5.0},
    )
    u = run(pid, [{"y": 297.0}, {"z": 8.0}, {"y": 296.0, "z": 5.0}])
    assert u == pytest.approx([54.0, 54.0 - 6.0, 50.0], rel=1e-13)


def test_a_step_that_is_not_the_sample_time_is_refused(pid):
    pid.init(parameters={"Ts": 1.0})
    with pytest.raises(Exception, match="DoStep"):
        pid.step(2.0)


def test_bad_parameters_fail_the_initialization(pid):
    with pytest.raises(Exception, match="ExitInitializationMode"):
        pid.init(parameters={"Xp": 0.0})


def test_model_exchange_is_refused(pid_fmus):
    from fmpy import extract

    path = pid_fmus["2.0"]
    md = read_model_description(str(path))
    fmu = FMU2Model(
        guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="pid", instanceName="x"
    )
    try:
        with pytest.raises(Exception, match="Failed to instantiate"):
            fmu.instantiate()
    finally:
        shutil.rmtree(fmu.unzipDirectory, ignore_errors=True)


def test_fmu_state_round_trip_and_reset(pid):
    seq = [{"r": 300.0 + k % 3, "y": 298.0 + 0.1 * k} for k in range(40)]
    pid.init(parameters={"Xp": 20.0, "Tn": 30.0, "Tv": 5.0}, inputs={"r": 300.0, "y": 298.0})
    run(pid, seq[:10])
    state = pid.fmu.getFMUState() if pid.fmi3 else pid.fmu.getFMUstate()
    t_saved = pid.time
    first = run(pid, seq[10:])
    (pid.fmu.setFMUState if pid.fmi3 else pid.fmu.setFMUstate)(state)
    pid.time = t_saved
    assert run(pid, seq[10:]) == first
    pid.init(parameters={"Xp": 20.0, "Tn": 30.0, "Tv": 5.0}, inputs={"r": 300.0, "y": 298.0})
    again = run(pid, seq)
    assert again[10:] == first
    assert len(set(first)) > 10  # the run does move


def test_readme_documents_every_input_output_and_parameter():
    text = (models.MODELS_DIR / "pid" / "README.md").read_text()
    for v in load_spec("pid").variables:
        if v.causality in ("input", "output", "parameter"):
            assert f"`{v.name}`" in text, v.name
