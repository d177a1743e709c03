"""Margins of a PID on a FOPDT plant: closed forms for a P controller, python-control (with a
Pade approximation of the delay) for PI and PID."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from assessment.advice.margins import loop_response, margins_of, pid_fopdt_margins

#: Pade order for the delay in python-control; its phase error at the crossovers of these loops
#: (w L < 2) is below 1e-9 rad, so the margins agree to the stated tolerance.
PADE_ORDER = 12
TOLERANCE = 1e-6  # relative


def test_a_p_controller_has_the_closed_form_margins():
    kp, k, t, dead = 4.0, 0.5, 120.0, 20.0
    m = pid_fopdt_margins(kp=kp, ti=None, td=0.0, gain=k, time_constant=t, dead_time=dead)
    # gain crossover: kp k / sqrt(1 + (w T)^2) = 1
    wc = math.sqrt((kp * k) ** 2 - 1) / t
    pm = 180.0 - math.degrees(math.atan(wc * t) + wc * dead)
    assert m.w_gain == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin == pytest.approx(pm, rel=1e-9)
    # phase crossover: atan(w T) + w L = pi, solved by bisection here
    lo, hi = 1e-6, math.pi / dead
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if math.atan(mid * t) + mid * dead < math.pi else (lo, mid)
    assert m.w_phase == pytest.approx(lo, rel=1e-9)
    assert m.gain_margin == pytest.approx(math.sqrt(1 + (lo * t) ** 2) / (kp * k), rel=1e-9)


def python_control_margins(kp, ti, td, k, t, dead, n=10.0):
    s = control.tf("s")
    c = kp * (1 + (1 / (ti * s) if ti else 0) + (td * s / (1 + td * s / n) if td else 0))
    num, den = control.pade(dead, PADE_ORDER)
    loop = c * k / (t * s + 1) * control.tf(num, den)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(loop)
    w = np.logspace(-5, 0, 50_000)
    ms = float(np.max(1 / np.abs(1 + loop(1j * w))))
    return gm, pm, wgc, wpc, ms


@pytest.mark.parametrize(
    "kp, ti, td, k, t, dead",
    [
        (2.0, 100.0, 0.0, 0.5, 120.0, 20.0),  # PI, the bundled FOPDT
        (1.5, 850.0, 0.0, 0.3, 200.0, 30.0),  # slow PI
        (10.0, 30.0, 0.0, 1.0, 50.0, 5.0),  # aggressive PI, small margins
        (2.5, 280.0, 30.0, 0.8, 150.0, 60.0),  # PID with its derivative filter
    ],
)
def test_pi_and_pid_margins_agree_with_python_control(kp, ti, td, k, t, dead):
    m = pid_fopdt_margins(kp=kp, ti=ti, td=td, gain=k, time_constant=t, dead_time=dead)
    gm, pm, wgc, wpc, ms = python_control_margins(kp, ti, td, k, t, dead)
    assert m.gain_margin == pytest.approx(gm, rel=TOLERANCE)
    assert m.phase_margin == pytest.approx(pm, rel=TOLERANCE)
    assert m.w_gain == pytest.approx(wgc, rel=TOLERANCE)
    assert m.w_phase == pytest.approx(wpc, rel=TOLERANCE)
    # python-control's Ms comes from a grid: ours, refined, is at least as large and close
    assert m.ms == pytest.approx(ms, rel=1e-5) and m.ms >= ms * (1 - 1e-12)


def test_the_plant_gain_sign_follows_the_action():
    a = pid_fopdt_margins(kp=2.0, ti=100.0, td=0.0, gain=0.5, time_constant=120.0, dead_time=20.0)
    b = pid_fopdt_margins(kp=2.0, ti=100.0, td=0.0, gain=-0.5, time_constant=120.0, dead_time=20.0)
    assert a == b


def test_the_sampled_loops_hold_adds_delay():
    model = {"gain": 0.5, "time_constant": 120.0, "dead_time": 20.0}
    held = margins_of(model, kp=2.0, ti=100.0, td=0.0, extra_delay=0.5)
    longer = margins_of({**model, "dead_time": 20.5}, kp=2.0, ti=100.0, td=0.0)
    assert held == longer
    assert margins_of(None, kp=2.0, ti=100.0, td=0.0) is None


def test_the_loop_response_is_the_transfer_function_on_the_imaginary_axis():
    w = np.array([1e-3, 1e-2, 0.1])
    mag, phase = loop_response(
        w, kp=2.0, ti=100.0, td=10.0, gain=0.5, time_constant=120.0, dead_time=20.0
    )
    jw = 1j * w
    direct = (
        2.0 * (1 + 1 / (100 * jw) + 10 * jw / (1 + jw)) * 0.5 * np.exp(-20 * jw) / (120 * jw + 1)
    )
    assert mag == pytest.approx(np.abs(direct), rel=1e-12)
    assert np.exp(1j * phase) == pytest.approx(direct / np.abs(direct), rel=1e-12)
