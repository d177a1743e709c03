"""The master loop against closed forms, a numpy simulation of the same plant, and itself
(the compiled loop against the Python loop)."""

from __future__ import annotations

import ctypes
import inspect
import json
import math
import os
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import models
from assessment.errors import SimulationError
from assessment.fmi import fmu
from assessment.fmi.bound import BoundFmu, FmuRun
from assessment.loop import cosim, native
from assessment.loop.controllers import PidController
from assessment.loop.port import LoopPort, RunLink

pytestmark = pytest.mark.filterwarnings("ignore::assessment.fmi.fmu_description.FmuWarning")

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="the compiled loop needs gcc")


@pytest.fixture(scope="module")
def fopdt(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("fmu") / "fopdt.fmu"
    shutil.copy(models.fmu_path("fopdt"), path)
    return path


@pytest.fixture(scope="module")
def fopdt3(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("fmu3") / "fopdt3.fmu"
    shutil.copy(models.fmu_path("fopdt", fmi_version="3.0"), path)
    return path


def open_fopdt(path: Path, *, fmi_type: str = "auto", **parameters) -> LoopPort:
    """The FOPDT opened and bound to the loop: the loop's port onto it."""
    return fmu.open_system(path, fmi_type=fmi_type, parameters=parameters).bind(y="y", u="u")


def steady(plant, y_target: float, *, t_end: float = 600.0, **options) -> cosim.SteadyState:
    """find_steady_state with output limits 0-100 %, direct action and 1 s steps unless given."""
    kwargs = {"u_min": 0, "u_max": 100, "action": "direct", "h": 1.0, **options}
    return cosim.find_steady_state(plant, y_target=y_target, t_end=t_end, **kwargs)


def numpy_fopdt(
    u_of: callable,
    *,
    n: int,
    h: float,
    K: float,
    T: float,
    L: float,
    y0: float,
    u_hist: float,
    d: np.ndarray,
    y_offset: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The FOPDT T x' = K u(t - L) + d - x, y = y_offset + x, discretised exactly for inputs
    held over each step (L a whole number of steps), in closed loop with u_of(k, y_k)."""
    m = round(L / h)
    a = math.exp(-h / T)
    y, u = np.zeros(n + 1), np.zeros(n + 1)
    x = y0 - y_offset
    for k in range(n + 1):
        y[k] = y_offset + x
        u[k] = u_of(k, y[k])
        if k == n:
            break
        ud = u[k - m] if k - m >= 0 else u_hist
        x = a * x + (1 - a) * (K * ud + d[k])
    return y, u


# --------------------------------------------------------------------------- the port


def test_the_fmu_layers_port_fits_the_loops_view_member_by_member(fopdt):
    def members(cls) -> dict[str, list[tuple[str, object]]]:
        return {
            name: [(p.name, p.kind) for p in inspect.signature(f).parameters.values()]
            for name, f in vars(cls).items()
            if callable(f) and not name.startswith("_")
        }

    for view, fmu_side in ((LoopPort, BoundFmu), (RunLink, FmuRun)):
        assert members(view) == members(fmu_side)
    plant = open_fopdt(fopdt)
    assert all(hasattr(plant, name) for name in LoopPort.__annotations__)
    assert plant.u_scale == 1.0 and plant.setpoint_input is False


# --------------------------------------------------------------------------- steady state


def test_steady_state_matches_the_closed_form(fopdt):
    # Started away from equilibrium (steady_start = 0), so the initialisation must settle:
    # y = y_offset + K u + d  =>  u* = (y_target - y_offset - d) / K
    plant = open_fopdt(
        fopdt, K=2.0, T=60.0, L=10.0, y_offset=290.0, steady_start=0.0, y_start=285.0
    )
    ss = steady(plant, 300.0, t_end=1800.0, inputs={"d": 1.0})
    assert ss.reachable
    assert ss.u == pytest.approx(4.5, abs=1e-6)
    assert ss.y == pytest.approx(300.0, abs=1e-6)
    assert abs(ss.drift) < 1e-6 and ss.t == 1800.0 and not ss.warnings


def test_unreachable_target_returns_the_limit(fopdt):
    plant = open_fopdt(fopdt, K=2.0, T=60.0, L=0.0, y_offset=290.0)
    ss = steady(plant, 500.0, inputs={"d": 1.0})
    assert not ss.reachable and ss.u == 100.0
    assert ss.y == pytest.approx(491.0, abs=1e-6)
    assert any("out of reach" in w for w in ss.warnings)


def test_reverse_acting_plant(fopdt):
    plant = open_fopdt(fopdt, K=-2.0, T=60.0, L=0.0, y_offset=290.0)
    ss = steady(plant, 280.0, action="reverse", inputs={"d": 0.0})
    assert ss.u == pytest.approx(5.0, abs=1e-6) and not ss.warnings


def test_action_mismatch_warns(fopdt):
    plant = open_fopdt(fopdt, K=2.0, T=60.0, L=0.0)
    ss = steady(plant, 10.0, action="reverse")
    assert any("reverse-acting" in w or "direct sense" in w for w in ss.warnings)


def test_runs_start_from_the_saved_steady_state(fopdt):
    plant = open_fopdt(fopdt, K=2.0, T=60.0, L=10.0, y_offset=290.0)
    ss = steady(plant, 300.0, t_end=1800.0, inputs={"d": 0.0})
    n = 300
    r = np.full(n + 1, 302.0)
    runs = []
    for kp in (2.0, 5.0, 2.0):
        runs.append(
            cosim.simulate(
                plant,
                PidController(kp, 80.0, h=1.0),
                t0=1800.0,
                n_steps=n,
                h=1.0,
                r=r,
                z={"d": np.zeros(n + 1)},
                start=ss,
            )
        )
    for traj in runs:
        assert traj.y[0] == pytest.approx(300.0, abs=1e-9)
        assert traj.t[0] == 1800.0 and traj.t[-1] == 2100.0
    # bumpless: the first output is the steady-state output, whatever the controller
    assert runs[0].u[0] == pytest.approx(ss.u, abs=1e-9)
    assert np.array_equal(runs[0].y, runs[2].y)  # restoring the state repeats a run exactly
    assert not np.allclose(runs[0].y, runs[1].y)


# --------------------------------------------------------------------------- closed loop


@pytest.mark.parametrize("use_native", [None, False])
def test_p_control_reaches_the_closed_form_steady_state(fopdt, use_native):
    # FOPDT without dead time under P control, u offset 0: y = K Kp r / (1 + K Kp).
    plant = open_fopdt(fopdt, K=2.0, T=60.0, L=0.0, y_offset=0.0)
    n = 400
    r = np.ones(n + 1)
    r[0] = 0.0  # at rest at t0 (r0 = y0 = 0, u0 = 0: bias 0), setpoint 1 from the first step
    traj = cosim.simulate(
        plant,
        PidController(3.0, None, h=1.0),
        t0=0.0,
        n_steps=n,
        h=1.0,
        r=r,
        z={"d": np.zeros(n + 1)},
        u0=0.0,
        native=use_native,
    )
    assert traj.y[-1] == pytest.approx(6.0 / 7.0, abs=1e-9)
    assert traj.u[-1] == pytest.approx(3.0 * (1 - 6.0 / 7.0), abs=1e-9)


PIDS = {
    "pi": dict(kp=3.0, ti=40.0),
    "pid": dict(kp=4.0, ti=50.0, td=8.0, derivative_filter=5.0),
    "saturating_clamp": dict(kp=30.0, ti=20.0, u_max=20.0),
    "saturating_back_calc": dict(
        kp=30.0, ti=20.0, td=2.0, u_max=20.0, anti_windup="back_calculation"
    ),
    "no_windup_guard": dict(kp=30.0, ti=20.0, u_max=20.0, anti_windup="none"),
    "saturating_conditional": dict(
        kp=30.0, ti=20.0, u_max=20.0, anti_windup="conditional_integration"
    ),
    "sampled": dict(kp=3.0, ti=40.0, td=4.0, sample_time=5.0),
    "reverse": dict(kp=3.0, ti=40.0, td=3.0, action="reverse"),
}


def closed_loop_case(system_path: Path, name: str, use_native, fmi_type="auto"):
    """A setpoint step at 610 s and a load step at 900 s after a 600 s initialisation; a
    reverse-acting plant (K < 0) for the reverse-acting controller."""
    p = dict(PIDS[name])
    reverse = p.get("action") == "reverse"
    K, y_offset = (-2.0, 310.0) if reverse else (2.0, 290.0)
    plant = open_fopdt(system_path, fmi_type=fmi_type, K=K, T=60.0, L=5.0, y_offset=y_offset)
    ss = cosim.find_steady_state(
        plant,
        y_target=300.0,
        u_min=p.get("u_min", 0.0),
        u_max=p.get("u_max", 100.0),
        action=p.get("action", "direct"),
        inputs={"d": 0.0},
        t_end=600.0,
        h=1.0,
    )
    assert ss.reachable and ss.u == pytest.approx(5.0, abs=1e-6)
    n = 600
    t = 600.0 + np.arange(n + 1)
    r = np.where(t >= 610.0, 296.0 if reverse else 304.0, 300.0)
    d = np.where(t >= 900.0, -3.0, 0.0)
    pid = PidController(h=1.0, **p)
    traj = cosim.simulate(
        plant,
        pid,
        t0=600.0,
        n_steps=n,
        h=1.0,
        r=r,
        z={"d": d},
        start=ss,
        record=["u_delayed"],
        native=use_native,
    )
    return SimpleNamespace(plant=plant, ss=ss, pid=pid, traj=traj, r=r, d=d, K=K, y_offset=y_offset)


@needs_gcc
@pytest.mark.parametrize("name", list(PIDS))
def test_compiled_loop_equals_python_loop(fopdt, name):
    a, b = closed_loop_case(fopdt, name, None), closed_loop_case(fopdt, name, False)
    pid_c, native_traj, pid_py, python_traj = a.pid, a.traj, b.pid, b.traj
    for key in ("y", "u"):
        np.testing.assert_allclose(
            getattr(native_traj, key), getattr(python_traj, key), rtol=0, atol=1e-12
        )
    np.testing.assert_allclose(
        native_traj.outputs["u_delayed"], python_traj.outputs["u_delayed"], rtol=0, atol=1e-12
    )
    # The controller state after the run is the same too (copied back from C).
    assert pid_c.state.integral == pytest.approx(pid_py.state.integral, abs=1e-12)
    assert pid_c.state.counter == pid_py.state.counter


@pytest.mark.parametrize("name", ["pi", "saturating_clamp", "sampled", "reverse"])
def test_loop_equals_a_numpy_simulation_of_the_plant(fopdt, name):
    c = closed_loop_case(fopdt, name, None)
    traj, r = c.traj, c.r
    ref = PidController(h=1.0, **PIDS[name])
    ref.reset(r0=r[0], y0=c.ss.y, u0=c.ss.u)
    y, u = numpy_fopdt(
        lambda k, yk: ref.step(float(k), r[k], yk, {}),
        n=len(r) - 1,
        h=1.0,
        K=c.K,
        T=60.0,
        L=5.0,
        y0=c.ss.y,
        u_hist=c.ss.u,
        d=c.d,
        y_offset=c.y_offset,
    )
    # The FMU integrates with RK4 substeps: equal to the exact discretisation to ~1e-12.
    np.testing.assert_allclose(traj.y, y, rtol=0, atol=1e-8)
    np.testing.assert_allclose(traj.u, u, rtol=0, atol=1e-7)
    # the dead time: the recorded delayed input is u five steps earlier
    np.testing.assert_allclose(traj.outputs["u_delayed"][5:], traj.u[:-5], atol=1e-12)


def test_fmi3_gives_the_fmi2_trajectory(fopdt, fopdt3):
    t2 = closed_loop_case(fopdt, "pid", None).traj
    t3 = closed_loop_case(fopdt3, "pid", None).traj
    t3py = closed_loop_case(fopdt3, "pid", False).traj
    np.testing.assert_allclose(t3.y, t2.y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t3.y, t3py.y, rtol=0, atol=1e-12)


def test_model_exchange_close_to_co_simulation(fopdt):
    cs = closed_loop_case(fopdt, "pi", None, fmi_type="cs").traj
    me = closed_loop_case(fopdt, "pi", None, fmi_type="me").traj
    assert np.max(np.abs(me.y - cs.y)) < 1e-3


@pytest.mark.parametrize("use_native", [None, False])
def test_setpoint_input_and_u_scale_reach_the_fmu(fopdt, use_native):
    # The FOPDT's input d plays the FMU's setpoint input: y = K * (0.5 u) + r at steady state.
    # P control, bumpless at u0 = 10: bias = 10 - (0.5 - 10.5) = 20, so u = (r - y) + 20;
    # with y = u + r this settles at u = 10, y = 10 + r for any r.
    system = fmu.open_system(fopdt, parameters={"K": 2.0, "T": 10.0, "L": 0.0})
    plant = system.bind(y="y", u="u", r="d", u_scale=0.5)
    n = 400
    r = np.full(n + 1, 1.5)
    r[0] = 0.5
    traj = cosim.simulate(
        plant,
        PidController(1.0, None, h=1.0),
        t0=0.0,
        n_steps=n,
        h=1.0,
        r=r,
        record=["u_delayed"],
        u0=10.0,
        native=use_native,
    )
    assert traj.y[0] == pytest.approx(10.5, abs=1e-12)
    assert traj.u[1] == pytest.approx(11.0, abs=1e-12)  # (1.5 - 10.5) + 20
    assert traj.y[-1] == pytest.approx(11.5, abs=1e-9) and traj.u[-1] == pytest.approx(10.0)
    np.testing.assert_allclose(traj.outputs["u_delayed"][1:], 0.5 * traj.u[:-1], atol=1e-12)


def test_time_comes_from_the_step_counter(fopdt):
    # h = 0.1 s for 1000 steps: accumulating t would end at 99.9999999999986 s.
    plant = open_fopdt(fopdt, K=2.0, T=10.0, L=0.0)
    h, n = 0.1, 1000
    r = np.ones(n + 1)
    r[0] = 0.0
    traj = cosim.simulate(plant, PidController(3.0, None, h=h), t0=0.0, n_steps=n, h=h, r=r, u0=0.0)
    assert traj.t[-1] == 100.0 and traj.t[7] == 7 * h
    assert traj.y[-1] == pytest.approx(6.0 / 7.0, abs=1e-9)


def test_trajectory_round_trips_through_json(fopdt):
    traj = closed_loop_case(fopdt, "pi", None).traj
    back = cosim.Trajectory.from_dict(json.loads(json.dumps(traj.to_dict())))
    for key in ("t", "y", "r", "u"):
        np.testing.assert_array_equal(getattr(back, key), getattr(traj, key))
    np.testing.assert_array_equal(back.z["d"], traj.z["d"])
    np.testing.assert_array_equal(back.outputs["u_delayed"], traj.outputs["u_delayed"])


def test_replay_when_the_fmu_cannot_save_its_state(fopdt, tmp_path):
    nostate = tmp_path / "nostate.fmu"
    with zipfile.ZipFile(fopdt) as zin, zipfile.ZipFile(nostate, "w") as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name == "modelDescription.xml":
                data = data.replace(b'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"')
            zout.writestr(name, data)
    with_state = closed_loop_case(fopdt, "pid", None)
    replayed = closed_loop_case(nostate, "pid", None)
    assert with_state.ss.state.handle is not None
    assert replayed.ss.state.handle is None and replayed.ss.state.replay is not None
    np.testing.assert_allclose(replayed.traj.y, with_state.traj.y, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- failures


@pytest.mark.parametrize("use_native", [None, False])
def test_input_the_fmu_refuses_raises_with_its_message(fopdt, use_native):
    plant = open_fopdt(fopdt, T=10.0, L=0.0)
    n = 50
    d = np.zeros(n + 1)
    d[20] = np.nan
    with pytest.raises(SimulationError) as e:
        cosim.simulate(
            plant,
            PidController(1.0, 10.0, h=1.0),
            t0=0.0,
            n_steps=n,
            h=1.0,
            r=np.zeros(n + 1),
            z={"d": d},
            native=use_native,
        )
    msg = e.value.message
    assert "fopdt.fmu" in msg and "t = 20 s (step 20)" in msg
    assert "[ERROR] fmi2SetReal" in msg  # the FMU's own words
    # the instance is usable afterwards
    assert cosim.run_open_loop(plant, u=1.0, t0=0.0, n_steps=5, h=1.0).y[0] == 1.0


def test_diverging_run_raises_at_the_same_step_in_both_loops(fopdt):
    # Positive feedback (a direct-acting plant under a reverse-acting controller, huge gain and
    # limits): y grows by about 2000x per step until it overflows; the FMU reports it.
    steps = []
    for use_native in (None, False):
        plant = open_fopdt(fopdt, K=2.0, T=10.0, L=0.0)
        pid = PidController(1e4, None, h=1.0, action="reverse", u_min=-1.7e308, u_max=1.7e308)
        r = np.full(201, 2.0)
        r[0] = 1.0  # the start is an (unstable) equilibrium: the setpoint step tips it over
        with pytest.raises(SimulationError) as e:
            cosim.simulate(plant, pid, t0=0.0, n_steps=200, h=1.0, r=r, u0=0.0, native=use_native)
        msg = e.value.message
        assert "doStep returned ERROR" in msg and "no longer finite" in msg  # the FMU's words
        assert "model exchange" in msg  # the hint for FMUs that diverge as co-simulation
        steps.append(msg.split("(step ")[1].split(")")[0])
    assert steps[0] == steps[1] and 50 < int(steps[0]) < 200


class FakeFmu:
    """A plant y_{k+1} = a y_k + b u_k behind C-callable FMI 2.0 functions, to drive the
    compiled loop without an FMU; y becomes inf at step ``inf_at``."""

    def __init__(self, a: float, b: float, y0: float, inf_at: int | None = None):
        self.a, self.b, self.y, self.u, self.k, self.inf_at = a, b, y0, 0.0, 0, inf_at
        dp = ctypes.POINTER(ctypes.c_double)
        vp = ctypes.POINTER(ctypes.c_uint)
        self.do_step = ctypes.CFUNCTYPE(
            ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int
        )(self._do_step)
        proto = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, vp, ctypes.c_size_t, dp)
        self.set_real, self.get_real = proto(self._set), proto(self._get)

    def _do_step(self, c, t, h, flag):
        self.k += 1
        self.y = math.inf if self.k == self.inf_at else self.a * self.y + self.b * self.u
        return 0

    def _set(self, c, vr, n, values):
        self.u = values[0]
        return 0

    def _get(self, c, vr, n, values):
        values[0] = self.y
        return 0

    def run(self, pid: PidController, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
        lib = native.load()
        n = len(r) - 1
        addr = lambda f: ctypes.cast(f, ctypes.c_void_p).value  # noqa: E731
        f = native.Fmu(2, 1, addr(self.do_step), addr(self.set_real), addr(self.get_real))
        c, s = pid.coefficients, pid.state
        p = native.Pid(
            c.kp,
            c.ci,
            c.ad,
            c.bd,
            c.bt,
            c.u_min,
            c.u_max,
            c.sign,
            c.anti_windup,
            c.ratio,
            1,
            s.integral,
            s.derivative,
            s.y_prev,
            s.u_hold,
            s.counter,
        )
        y, u = np.zeros(n + 1), np.zeros(n + 1)
        vr = np.zeros(1, dtype=np.uint32)
        buf_in, buf_out, empty = np.zeros(1), np.zeros(1), np.zeros(1)
        r = np.ascontiguousarray(r, dtype=float)
        dp = lambda x: x.ctypes.data  # noqa: E731
        vrp = vr.ctypes.data
        io = native.Io(
            n,
            0.0,
            1.0,
            1.0,
            1,
            vrp,
            0,
            0,
            dp(r),
            dp(empty),
            1,
            vrp,
            dp(y),
            dp(u),
            dp(empty),
            dp(buf_in),
            dp(buf_out),
        )
        res = native.Result()
        reason = lib.loopcheck_run(
            ctypes.byref(f), ctypes.byref(p), ctypes.byref(io), ctypes.byref(res)
        )
        return y, u, reason, res.step


@needs_gcc
@pytest.mark.parametrize("name", list(PIDS))
def test_compiled_pid_equals_python_pid_on_a_plant_in_python(name):
    p = {**PIDS[name], "u_min": -50.0} if name == "reverse" else PIDS[name]
    a, b = 0.95, (-0.1 if name == "reverse" else 0.1)
    r = np.where(np.arange(301) >= 5, 3.0, 1.0)
    pid_c = PidController(h=1.0, **p)
    pid_c.reset(r0=1.0, y0=1.0, u0=10.0)
    y_c, u_c, reason, _ = FakeFmu(a, b, 1.0).run(pid_c, r)
    assert reason == native.OK
    pid_py = PidController(h=1.0, **p)
    pid_py.reset(r0=1.0, y0=1.0, u0=10.0)
    y_py, u_py, yk = np.zeros(301), np.zeros(301), 1.0
    for k in range(301):
        y_py[k] = yk
        u_py[k] = pid_py.step(float(k), r[k], yk, {})
        yk = a * yk + b * u_py[k]
    np.testing.assert_allclose(y_c, y_py, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-12)


@needs_gcc
def test_compiled_loop_stops_at_a_non_finite_output():
    pid = PidController(1.0, 10.0, h=1.0)
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    y, _, reason, step = FakeFmu(0.9, 0.1, 0.0, inf_at=7).run(pid, np.ones(21))
    assert reason == native.NOT_FINITE and step == 7 and math.isinf(y[7])


def test_controller_returning_nan_is_reported(fopdt):
    class Broken:
        def reset(self, *, r0, y0, u0):
            pass

        def step(self, t, r, y, z):
            return math.nan if t >= 3 else 1.0

    plant = open_fopdt(fopdt, T=10.0, L=0.0)
    with pytest.raises(SimulationError, match="controller returned"):
        cosim.simulate(plant, Broken(), t0=0.0, n_steps=10, h=1.0, r=np.zeros(11))


def test_any_controller_runs_in_the_python_loop(fopdt):
    seen = []

    class Constant:
        def reset(self, *, r0, y0, u0):
            seen.append(("reset", r0, y0, u0))

        def step(self, t, r, y, z):
            seen.append(("step", t, z["d"]))
            return 4.0

    plant = open_fopdt(fopdt, K=1.0, T=5.0, L=0.0)
    traj = cosim.simulate(
        plant,
        Constant(),
        t0=0.0,
        n_steps=100,
        h=1.0,
        r=np.zeros(101),
        z={"d": np.full(101, 1.0)},
        u0=4.0,
    )
    assert traj.y[-1] == pytest.approx(5.0, abs=1e-9)  # K u + d
    assert seen[0] == ("reset", 0.0, 5.0, 4.0) and seen[1] == ("step", 0.0, 1.0)
    assert len(seen) == 102


# --------------------------------------------------------------------------- the build


@needs_gcc
def test_build_is_keyed_by_the_source_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("LOOPCHECK_CACHE_DIR", str(tmp_path))
    path = native.build()
    assert path.parent == tmp_path and path.exists()
    mtime = path.stat().st_mtime_ns
    assert native.build() == path and path.stat().st_mtime_ns == mtime
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left behind


@needs_gcc
def test_concurrent_builds_are_safe(tmp_path):
    code = (
        "import ctypes; from assessment.loop import native; "
        "lib = ctypes.CDLL(str(native.build())); print(lib.loopcheck_run is not None)"
    )
    env = {**os.environ, "LOOPCHECK_CACHE_DIR": str(tmp_path)}
    procs = [
        subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert outs == ["True"] * 3
    assert len(list(tmp_path.glob("*.so"))) == 1


def test_without_gcc_the_python_loop_runs_after_one_warning(fopdt, tmp_path, monkeypatch):
    monkeypatch.setenv("LOOPCHECK_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    native._reset_for_tests()
    try:
        plant = open_fopdt(fopdt, K=2.0, T=60.0, L=0.0)
        n = 400
        r = np.ones(n + 1)
        r[0] = 0.0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for _ in range(2):
                traj = cosim.simulate(
                    plant,
                    PidController(3.0, None, h=1.0),
                    t0=0.0,
                    n_steps=n,
                    h=1.0,
                    r=r,
                    u0=0.0,
                )
        loop_warnings = [w for w in caught if issubclass(w.category, native.NativeLoopWarning)]
        assert len(loop_warnings) == 1 and "gcc" in str(loop_warnings[0].message)
        assert traj.y[-1] == pytest.approx(6.0 / 7.0, abs=1e-9)
    finally:
        native._reset_for_tests()
