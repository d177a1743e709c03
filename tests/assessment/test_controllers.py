"""The built-in PID against sequences computed by hand from the difference equations."""

from __future__ import annotations

import pytest

from assessment.loop.controllers import Controller, PidController


def run(pid: PidController, points: list[tuple[float, float]]) -> list[float]:
    """Outputs for a list of (r, y) at consecutive steps."""
    return [pid.step(float(k), r, y, {}) for k, (r, y) in enumerate(points)]


def test_p_only_adds_the_bias_from_the_bumpless_reset():
    pid = PidController(2.0, None, h=1.0)
    pid.reset(r0=0.0, y0=0.0, u0=10.0)  # bias I = 10 - 2 * 0 = 10
    # u = 2 e + 10
    assert run(pid, [(1, 0), (1, 0.5), (2, 0.5), (2, 3)]) == pytest.approx([12, 11, 13, 8])


def test_pi_integrates_with_forward_euler():
    pid = PidController(2.0, 4.0, h=1.0)  # ci = Kp h / Ti = 0.5
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    # e: 1, 1, 0.5, 0, -0.5; I before each step: 0, 0.5, 1.0, 1.25, 1.25
    u = run(pid, [(1, 0), (1, 0), (1, 0.5), (1, 1), (1, 1.5)])
    assert u == pytest.approx([2.0, 2.5, 2.0, 1.25, 0.25], abs=1e-12)


def test_pid_filtered_derivative_on_the_measurement():
    # Td = 3, N = 3, h = 1: ad = 3 / 6 = 0.5, bd = 2 * 3 * 3 / 6 = 3; ci = 0.5
    pid = PidController(2.0, 4.0, 3.0, h=1.0, derivative_filter=3.0)
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    # D: 0, -0.6, -1.5, -0.75, -0.075 ; I: 0, 0.5, 0.9, 1.1, 1.3
    u = run(pid, [(1, 0), (1, 0.2), (1, 0.6), (1, 0.6), (1, 0.5)])
    assert u == pytest.approx([2.0, 1.5, 0.2, 1.15, 2.225], abs=1e-12)


def test_setpoint_change_gives_no_derivative_kick():
    pid = PidController(1.0, None, 5.0, h=1.0, u_min=-100)
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    # Only P reacts to a setpoint step: the derivative acts on y, which did not move.
    assert run(pid, [(0, 0), (10, 0), (10, 0)]) == pytest.approx([0, 10, 10])


def test_clamping_stops_integrating_while_saturated():
    # ci = 10 * 1 / 2 = 5; u_max = 15
    pid = PidController(10.0, 2.0, h=1.0, u_max=15.0, anti_windup="clamping")
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    # v: 10, 15 (not beyond), 20 (held: I stays 10), 20, then e = -1: v = 0, -5 (held low)
    u = run(pid, [(1, 0)] * 4 + [(1, 2)] * 2)
    assert u == pytest.approx([10, 15, 15, 15, 0, 0])
    assert pid.state.integral == pytest.approx(5.0)


def test_without_anti_windup_the_integral_winds_up():
    pid = PidController(10.0, 2.0, h=1.0, u_max=15.0, anti_windup="none")
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    # I: 0, 5, 10, 15, 20, 15 -> after the error reverses, v = -10 + 20 = 10, -10 + 15 = 5
    u = run(pid, [(1, 0)] * 4 + [(1, 2)] * 2)
    assert u == pytest.approx([10, 15, 15, 15, 10, 5])


def test_back_calculation_tracks_the_limited_output():
    # ci = 5, bt = h / Tt = 0.5, u_max = 15
    pid = PidController(
        10.0, 2.0, h=1.0, u_max=15.0, anti_windup="back_calculation", tracking_time=2.0
    )
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    # I: 0, 5, 10, 12.5, 13.75, 8.75 ; v: 10, 15, 20, 22.5, 3.75, -1.25
    u = run(pid, [(1, 0)] * 4 + [(1, 2)] * 2)
    assert u == pytest.approx([10, 15, 15, 15, 3.75, 0], abs=1e-12)
    assert pid.state.integral == pytest.approx(4.375)


def test_default_tracking_time():
    assert PidController(1.0, 4.0, 1.0, h=1.0).tracking_time == pytest.approx(2.0)  # sqrt(Ti Td)
    assert PidController(1.0, 4.0, 0.0, h=1.0).tracking_time == pytest.approx(4.0)  # Ti


def test_reverse_action_pi():
    pid = PidController(2.0, 4.0, h=1.0, action="reverse")
    pid.reset(r0=20.0, y0=20.0, u0=50.0)
    # e = y - r: 1, 1, -1 ; I: 50, 50.5, 51
    assert run(pid, [(20, 21), (20, 21), (20, 19)]) == pytest.approx([52, 52.5, 49])


def test_reverse_action_derivative_raises_u_when_y_rises():
    pid = PidController(2.0, 4.0, 3.0, h=1.0, action="reverse", derivative_filter=3.0)
    pid.reset(r0=20.0, y0=20.0, u0=50.0)
    # D = 0.5 D - 3 * (-1) * dy: 3, 1.5, -5.25
    assert run(pid, [(20, 21), (20, 21), (20, 19)]) == pytest.approx([55, 54, 43.75])


def test_sample_time_holds_the_output_between_samples():
    pid = PidController(2.0, 4.0, h=1.0, sample_time=2.0)  # Ts = 2: ci = 2 * 2 / 4 = 1
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    # samples at k = 0, 2, 4: e 1, 0.75, 0 ; I 0, 1, 1.75
    u = run(pid, [(1, 0), (1, 0.5), (1, 0.25), (1, 0.9), (1, 1.0)])
    assert u == pytest.approx([2, 2, 2.5, 2.5, 1.75])


def test_sample_time_enters_the_derivative_filter():
    # Td = 2, N = 1, Ts = 2: ad = 2 / 4 = 0.5, bd = 1 * 2 * 1 / 4 = 0.5
    pid = PidController(1.0, None, 2.0, h=1.0, derivative_filter=1.0, sample_time=2.0, u_min=-100)
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    u = run(pid, [(0, 0), (0, 1), (0, 1), (0, 1), (0, 1)])
    assert u == pytest.approx([0, 0, -1.5, -1.5, -1.25])


def test_bumpless_start_returns_u0_at_the_reset_point():
    pid = PidController(3.0, 50.0, 10.0, h=1.0)
    pid.reset(r0=295.0, y0=293.0, u0=40.0)
    assert pid.step(0.0, 295.0, 293.0, {}) == pytest.approx(40.0, abs=1e-12)


def test_reset_clamps_u0_into_the_limits():
    pid = PidController(1.0, 10.0, h=1.0, u_max=80.0)
    pid.reset(r0=1.0, y0=1.0, u0=120.0)
    assert pid.step(0.0, 1.0, 1.0, {}) == pytest.approx(80.0)


def test_output_limits_default_to_percent():
    pid = PidController(100.0, None, h=1.0)
    pid.reset(r0=0.0, y0=0.0, u0=0.0)
    assert run(pid, [(5, 0), (-5, 0)]) == [100.0, 0.0]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"kp": 0.0, "ti": 1.0},
        {"kp": 1.0, "ti": -1.0},
        {"kp": 1.0, "ti": 1.0, "td": -1.0},
        {"kp": 1.0, "ti": 1.0, "sample_time": 1.5},
        {"kp": 1.0, "ti": 1.0, "u_min": 10.0, "u_max": 5.0},
        {"kp": 1.0, "ti": 1.0, "action": "sideways"},
        {"kp": 1.0, "ti": 1.0, "anti_windup": "magic"},
    ],
)
def test_invalid_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        PidController(h=1.0, **kwargs)


def test_pid_is_a_controller():
    assert isinstance(PidController(1.0, 1.0, h=1.0), Controller)
