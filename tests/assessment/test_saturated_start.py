"""A start at the output limit that the plant cannot leave: the integral starts where each
anti-windup scheme holds it on a controller held there for long, and the first 60 s after a
setpoint step follow the hand computation.

The plant is the FOPDT FMU with a dead time of 80 s: for the first 80 steps after the step the
measurement stays at the steady state's y0, so the error is the constant e1 = r1 - y0 and the
output is a closed form of k, per scheme (controllers' module docstring):

    clamping:                u_k = u_min + Kp (e1 - e0) + k ci e1
    back_calculation:        u_k = u_min + Kp (e1 - e0 (1 - Tt/Ti)) + k ci e1
    conditional_integration: u_k = u_min + Kp e1 + k ci e1

while below u_max; at u_max clamping and conditional integration stop integrating and the
output stays at u_max; back-calculation pulls its integral back by bt (u_max - v).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import models
from assessment.fmi import fmu
from assessment.loop import cosim
from assessment.loop.controllers import PidController

pytestmark = pytest.mark.filterwarnings("ignore::assessment.fmi.fmu_description.FmuWarning")

KP, TI, H = 2.0, 50.0, 1.0
CI = KP * H / TI  # 0.04 %/K a step
R0, R1 = 285.0, 300.0  # the plant's y at u = 0 % is 290 K: r0 is out of reach, r1 is not
Y0 = 290.0
E0, E1 = R0 - Y0, R1 - Y0  # -5 K, +10 K


@pytest.fixture(scope="module")
def fopdt(tmp_path_factory):
    path = tmp_path_factory.mktemp("fmu") / "fopdt.fmu"
    shutil.copy(models.fmu_path("fopdt"), path)
    return path


def run(fopdt, scheme: str, *, native: bool | None, u_max: float = 100.0, tt=None):
    system = fmu.open_system(fopdt, parameters={"K": 1.0, "T": 60.0, "L": 80.0, "y_offset": Y0})
    plant = system.bind(y="y", u="u")
    ss = cosim.find_steady_state(
        plant,
        y_target=R0,
        u_min=0.0,
        u_max=u_max,
        action="direct",
        inputs={"d": 0.0},
        t_end=1200.0,
        h=H,
    )
    assert not ss.reachable and ss.u == 0.0 and ss.y == pytest.approx(Y0, abs=1e-9)
    pid = PidController(KP, TI, h=H, u_max=u_max, anti_windup=scheme, tracking_time=tt)
    n = 60
    traj = cosim.simulate(
        plant,
        pid,
        t0=ss.t,
        n_steps=n,
        h=H,
        r=np.full(n + 1, R1),
        z={"d": np.zeros(n + 1)},
        start=ss,
        r_before=R0,
        native=native,
    )
    return np.asarray(traj.u, dtype=float)


def by_hand(scheme: str, *, u_max: float = 100.0, tt: float = TI) -> np.ndarray:
    """u_0 .. u_59 of the module docstring, saturation at u_max included."""
    first = {
        "clamping": KP * (E1 - E0),
        "none": KP * (E1 - E0),
        "back_calculation": KP * (E1 - E0 * (1 - tt / TI)),
        "conditional_integration": KP * E1,
    }[scheme]
    integral = first - KP * E1
    out = []
    for _ in range(60):
        v = KP * E1 + integral
        u = min(v, u_max)
        out.append(u)
        if scheme == "back_calculation":
            integral += CI * E1 + (H / tt) * (u - v)
        elif scheme == "none" or v <= u_max:
            integral += CI * E1
    return np.array(out)


@pytest.mark.parametrize("native", [None, False])
@pytest.mark.parametrize("scheme", ["clamping", "back_calculation", "conditional_integration"])
def test_the_first_60_s_after_a_step_from_saturation_follow_the_hand_computation(
    fopdt, scheme, native
):
    u = run(fopdt, scheme, native=native)
    # hand figures: clamping starts at 2 * 15 = 30 %, conditional integration at 2 * 10 = 20 %,
    # back-calculation with Tt = Ti like clamping without the kick of e0: 20 %
    assert u[0] == pytest.approx({"clamping": 30.0}.get(scheme, 20.0), abs=1e-12)
    np.testing.assert_allclose(u[:60], by_hand(scheme), rtol=0, atol=1e-9)


@pytest.mark.parametrize("native", [None, False])
@pytest.mark.parametrize("scheme", ["clamping", "back_calculation", "conditional_integration"])
def test_at_the_upper_limit_each_scheme_holds_or_pulls_back_its_integral(fopdt, scheme, native):
    # u_max 31 %: clamping (30 % + 0.4 % a step) reaches it in 3 steps, the others later.
    u = run(fopdt, scheme, native=native, u_max=31.0, tt=20.0)
    np.testing.assert_allclose(u[:60], by_hand(scheme, u_max=31.0, tt=20.0), rtol=0, atol=1e-9)
    assert u.max() == pytest.approx(31.0)


def test_a_start_inside_the_limits_stays_bumpless_for_every_scheme():
    for scheme in ("clamping", "back_calculation", "conditional_integration", "none"):
        pid = PidController(KP, TI, h=H, anti_windup=scheme)
        pid.reset(r0=300.0, y0=299.0, u0=40.0)
        assert pid.step(0.0, 300.0, 299.0) == pytest.approx(40.0, abs=1e-12)
