"""FOPDT: the analytic step response after the dead time, steady states, the dead time as
part of the FMU state."""

from __future__ import annotations

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from .conftest import Slave

K, T, L, Y0 = 0.8, 45.0, 10.5, 290.0  # L deliberately no multiple of the step


def _analytic(t: np.ndarray, t_step: float, du: float) -> np.ndarray:
    late = t - t_step - L
    return Y0 + np.where(late > 0, K * du * (1.0 - np.exp(-np.clip(late, 0, None) / T)), 0.0)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_co_simulation_step_response_is_analytic(fmus, version):
    s = Slave(fmus["fopdt", version])
    try:
        s.init(parameters={"K": K, "T": T, "L": L, "y_offset": Y0}, inputs={"u": 0.0})
        ys = [s.get("y")[0]]
        for k in range(300):
            if k == 20:
                s.set(u=50.0)  # the step at t = 20 s
            s.step(1.0)
            ys.append(s.get("y")[0])
    finally:
        s.free()
    t = np.arange(301.0)
    np.testing.assert_allclose(ys, _analytic(t, 20.0, 50.0), rtol=0, atol=1e-9)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_model_exchange_step_response_is_analytic(fmus, version):
    sig = np.array(
        [(0.0, 0.0), (20.0, 0.0), (20.0, 50.0), (300.0, 50.0)],
        dtype=[("time", float), ("u", float)],
    )
    res = fmpy.simulate_fmu(
        str(fmus["fopdt", version]),
        fmi_type="ModelExchange",
        stop_time=300.0,
        output_interval=1.0,
        input=sig,
        output=["y"],
        start_values={"K": K, "T": T, "L": L, "y_offset": Y0},
    )
    np.testing.assert_allclose(res["y"], _analytic(res["time"], 20.0, 50.0), rtol=0, atol=2e-3)


def test_steady_start_includes_the_disturbance(fmus):
    s = Slave(fmus["fopdt", "2.0"])
    try:
        s.init(parameters={"K": K, "y_offset": Y0}, inputs={"u": 30.0, "d": -2.0})
        y0 = s.get("y")[0]
        s.step(1.0, 200)
        assert y0 == pytest.approx(Y0 + K * 30.0 - 2.0, abs=1e-12)
        assert s.get("y")[0] == pytest.approx(y0, abs=1e-12)
    finally:
        s.free()


def test_start_at_a_given_output(fmus):
    s = Slave(fmus["fopdt", "2.0"])
    try:
        s.init(parameters={"T": T, "steady_start": 0, "y_start": 5.0}, inputs={"u": 0.0})
        assert s.get("y")[0] == 5.0
        s.step(1.0, 45)  # decays towards K*0 with T
        assert s.get("y")[0] == pytest.approx(5.0 * np.exp(-1.0), abs=1e-8)
    finally:
        s.free()


def test_dead_time_in_flight_is_part_of_the_fmu_state(fmus):
    """Save the state while a step is still inside the dead time, change the input, restore:
    the delayed step still arrives, and the run continues exactly as before."""
    s = Slave(fmus["fopdt", "2.0"])
    try:
        s.init(parameters={"L": 60.0, "T": T}, inputs={"u": 0.0})
        s.set(u=40.0)
        s.step(1.0, 30)  # the step is 30 s into the dead time
        state = s.fmu.getFMUstate()
        s.step(1.0, 100)
        first = s.get("y", "u_delayed")
        s.fmu.setFMUstate(state)
        s.time = 30.0
        s.step(1.0, 100)
        assert s.get("y", "u_delayed") == first
        assert first[1] == 40.0
        s.fmu.freeFMUstate(state)
    finally:
        s.free()


def test_invalid_time_constant_fails_initialization(fmus):
    s = Slave(fmus["fopdt", "2.0"])
    try:
        with pytest.raises(FMICallException, match="ExitInitializationMode"):
            s.init(parameters={"T": 0.0})
    finally:
        s.free()
