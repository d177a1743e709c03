"""Every FMU: valid model description, co-simulation and model exchange in FMI 2.0 and 3.0
against the stored reference result, FMU state round trips, reset, value references."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from models.reference import CASES, read_reference, run_case
from models.spec import load_spec

from .conftest import MODELS, Slave

VERSIONS = ("2.0", "3.0")


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", MODELS)
def test_fmu_passes_validation(fmus, name, version):
    assert validate_fmu(str(fmus[name, version])) == []


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", MODELS)
def test_description_matches_the_table(fmus, name, version):
    md = read_model_description(str(fmus[name, version]))
    spec = load_spec(name)
    got = {v.name: (v.valueReference, v.causality) for v in md.modelVariables}
    want = {v.name: (v.vr, v.causality) for v in spec.variables}
    assert got == want
    assert md.coSimulation is not None and md.modelExchange is not None
    assert md.numberOfContinuousStates == len(spec.states)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", MODELS)
def test_binary_start_values_match_the_description(fmus, name, version):
    """Reading every start value through its value reference from the binary gives the XML's
    start value: the C tables and the description use the same references."""
    s = Slave(fmus[name, version])
    try:
        with_start = [v for v in s.description.modelVariables if v.start is not None]
        assert with_start
        got = s.get(*(v.name for v in with_start))
        assert got == [float(v.start) for v in with_start]
    finally:
        s.free()


def test_binary_refuses_a_foreign_guid(fmus):
    path = fmus["fopdt", "2.0"]
    from fmpy import extract

    md = read_model_description(str(path))
    fmu = FMU2Slave(
        guid="{00000000-0000-0000-0000-000000000000}",
        unzipDirectory=extract(str(path)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="x",
    )
    try:
        with pytest.raises(Exception, match="Failed to instantiate"):
            fmu.instantiate()
    finally:
        shutil.rmtree(fmu.unzipDirectory, ignore_errors=True)


def _assert_matches_reference(name: str, got: dict, atol_of_range: float) -> None:
    ref = read_reference(name)
    np.testing.assert_allclose(got["time"], ref["time"], rtol=0, atol=1e-9)
    # Outputs with direct feedthrough jump at an input step; the two interfaces report either
    # side of the jump at that instant, so those instants are left out.
    steps = [t for s in CASES[name].steps.values() for t, _ in s if t > 0]
    keep = ~np.isin(ref["time"], steps)
    for out in CASES[name].outputs:
        span = float(np.ptp(ref[out])) or 1.0
        np.testing.assert_allclose(
            got[out][keep], ref[out][keep], rtol=0, atol=atol_of_range * span, err_msg=out
        )


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", MODELS)
def test_co_simulation_reproduces_the_reference(fmus, name, version):
    _assert_matches_reference(
        name, run_case(name, fmi_version=version, fmi_type="CoSimulation"), 1e-8
    )


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", MODELS)
def test_model_exchange_agrees_with_the_reference(fmus, name, version):
    """CVode on the model equations (a second integrator) agrees with the internal RK4."""
    _assert_matches_reference(
        name, run_case(name, fmi_version=version, fmi_type="ModelExchange"), 3e-3
    )


def _run(s: Slave, seconds: int, h: float = 1.0) -> list[float]:
    out = []
    for _ in range(seconds):
        s.step(h)
        out.append(s.get(s._y)[0])
    return out


_Y = {"fopdt": "y", "reheater": "T_air_out", "room": "T_room"}
_U = {
    "fopdt": ("u", 0.0, 60.0),
    "reheater": ("pump_speed", 20.0, 70.0),
    "room": ("valve_position", 20.0, 80.0),
}


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", MODELS)
def test_fmu_state_round_trip(fmus, name, version):
    s = Slave(fmus[name, version])
    s._y = _Y[name]
    u, u0, u1 = _U[name]
    try:
        s.init(inputs={u: u0})
        s.set(**{u: u1})
        _run(s, 30)
        state = s.fmu.getFMUState() if s.fmi3 else s.fmu.getFMUstate()
        t_saved = s.time
        first = _run(s, 200)
        (s.fmu.setFMUState if s.fmi3 else s.fmu.setFMUstate)(state)
        s.time = t_saved
        second = _run(s, 200)
        (s.fmu.freeFMUState if s.fmi3 else s.fmu.freeFMUstate)(state)
        assert second == first
        assert first[-1] != first[0]  # the run does move
    finally:
        s.free()


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", MODELS)
def test_reset_gives_the_same_run_again(fmus, name, version):
    s = Slave(fmus[name, version])
    s._y = _Y[name]
    u, u0, u1 = _U[name]
    try:
        runs = []
        for _ in range(2):
            s.init(inputs={u: u0})
            s.set(**{u: u1})
            runs.append(_run(s, 300))
        assert runs[0] == runs[1]
    finally:
        s.free()


def test_fixed_parameter_cannot_change_after_initialization(fmus):
    s = Slave(fmus["fopdt", "2.0"])
    try:
        s.init()
        with pytest.raises(FMICallException, match="SetReal"):
            s.set(K=2.0)
        s.set(u=10.0)  # inputs may change at any time
    finally:
        s.free()
