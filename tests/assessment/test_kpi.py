"""KPIs against closed forms, hand computations and python-control's step_info."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from assessment.advice.kpi import ALL_NAMES, KPI_NAMES, compute_kpis, integral_kpi

# -- integral KPIs -------------------------------------------------------------------------------

A = 2.5  # K
TAU = 50.0  # s
T_STEP = 100.0  # s


def exponential_error(h: float, *, amplitude: float = A):
    """A trajectory whose error is e = amplitude * exp(-tau / TAU) from T_STEP on, 40 TAU long.

    Before the step the error is large, so a window that leaks would show.
    """
    t = np.arange(0.0, T_STEP + 40 * TAU + h / 2, h)
    tau = t - T_STEP
    e = np.where(tau >= 0, amplitude * np.exp(-np.maximum(tau, 0) / TAU), 1e3)
    r = np.full_like(t, 293.15)
    return t, r, r - e, np.full_like(t, 50.0)


# Closed forms of int_0^inf f dt for e = A exp(-t/TAU).
CLOSED_FORMS = {
    "iae": lambda a: abs(a) * TAU,
    "itae": lambda a: abs(a) * TAU**2,
    "ise": lambda a: a**2 * TAU / 2,
    "itse": lambda a: a**2 * TAU**2 / 4,
}


@pytest.mark.parametrize("name", KPI_NAMES)
@pytest.mark.parametrize("amplitude", [A, -A])
def test_integral_kpis_match_the_closed_forms_of_an_exponential_error(name, amplitude):
    # h = TAU / 1000: the trapezoid's relative error is about (h/TAU)^2 / 12 ~ 1e-7 and the
    # window of 40 TAU cuts off exp(-40) ~ 4e-18 of the tail, so rtol = 1e-6 holds with margin,
    # while a rectangle rule (relative error h / (2 TAU) = 5e-4) would fail it.
    t, r, y, u = exponential_error(TAU / 1000, amplitude=amplitude)
    kpis = compute_kpis(t, r, y, u, t_step=T_STEP)
    assert kpis[name] == pytest.approx(CLOSED_FORMS[name](amplitude), rel=1e-6)


def test_integral_kpi_trapezoid_by_hand():
    # tau = [0, 1, 3], e = [2, -1, 4]
    # IAE  = 1*(2+1)/2 + 2*(1+4)/2 = 6.5
    # ITAE = f=[0,1,12]: 1*(0+1)/2 + 2*(1+12)/2 = 13.5
    # ISE  = f=[4,1,16]: 1*(4+1)/2 + 2*(1+16)/2 = 19.5
    # ITSE = f=[0,1,48]: 1*(0+1)/2 + 2*(1+48)/2 = 49.5
    tau = np.array([0.0, 1.0, 3.0])
    e = np.array([2.0, -1.0, 4.0])
    assert integral_kpi("iae", tau, e) == 6.5
    assert integral_kpi("itae", tau, e) == 13.5
    assert integral_kpi("ise", tau, e) == 19.5
    assert integral_kpi("itse", tau, e) == 49.5


def test_integral_kpi_rejects_an_unknown_name():
    with pytest.raises(ValueError, match="unknown integral KPI"):
        integral_kpi("iae2", np.zeros(3), np.zeros(3))


def test_integral_kpi_leaves_its_inputs_alone():
    tau = np.array([0.0, 1.0, 2.0])
    e = np.array([-1.0, 2.0, -3.0])
    integral_kpi("itae", tau, e)
    integral_kpi("itse", tau, e)
    assert e.tolist() == [-1.0, 2.0, -3.0] and tau.tolist() == [0.0, 1.0, 2.0]


def test_window_keeps_the_sample_at_the_step_when_k_times_h_rounds_below_it():
    # 3 * 0.3 = 0.8999999999999999 < 0.9: the sample is still the one at the step.
    t = np.arange(10) * 0.3
    e = np.where(np.arange(10) >= 3, 1.0, 100.0)
    r = np.zeros(10)
    kpis = compute_kpis(t, r, r - e, np.zeros(10), t_step=0.9)
    assert kpis["iae"] == pytest.approx(6 * 0.3)  # e = 1 over samples 3..9 = 6 intervals


# -- step metrics against python-control ---------------------------------------------------------


def second_order(r0: float, r1: float, *, zeta: float = 0.4, wn: float = 0.02, h: float = 1.0):
    """A setpoint step r0 -> r1 at T_STEP and the underdamped second-order response to it."""
    t = np.arange(0.0, T_STEP + 1800.0 + h / 2, h)
    tau = np.maximum(t - T_STEP, 0.0)
    wd = wn * math.sqrt(1 - zeta**2)
    shape = 1 - np.exp(-zeta * wn * tau) * (
        np.cos(wd * tau) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tau)
    )
    y = r0 + (r1 - r0) * shape
    r = np.where(t >= T_STEP, r1, r0)
    return t, r, y, np.full_like(t, 40.0)


def step_info_reference(t, y, r0, r1, band):
    window = t >= T_STEP
    return control.step_info(
        y[window] - r0, t[window] - T_STEP, final_output=r1 - r0, SettlingTimeThreshold=band
    )


@pytest.mark.parametrize(("r0", "r1"), [(291.5, 297.0), (297.0, 291.5)])
@pytest.mark.parametrize("band", [0.05, 0.02])
def test_step_metrics_equal_step_info(r0, r1, band):
    # Both work on the sample grid with the same thresholds, so the times agree exactly.
    t, r, y, u = second_order(r0, r1)
    kpis = compute_kpis(t, r, y, u, t_step=T_STEP, settling_band=band)
    info = step_info_reference(t, y, r0, r1, band)
    assert kpis["rise_time"] == info["RiseTime"]
    assert kpis["settling_time"] == info["SettlingTime"]
    assert kpis["overshoot"] == pytest.approx(info["Overshoot"], rel=1e-12)


def test_overshoot_is_close_to_the_analytic_second_order_overshoot():
    # exp(-pi zeta / sqrt(1 - zeta^2)) = 25.4 % for zeta = 0.4; the 1 s grid misses the peak by
    # less than 0.1 % of the step here (the peak is flat: y' = 0 there).
    t, r, y, u = second_order(290.0, 295.0)
    expected = 100 * math.exp(-math.pi * 0.4 / math.sqrt(1 - 0.4**2))
    assert compute_kpis(t, r, y, u, t_step=T_STEP)["overshoot"] == pytest.approx(expected, abs=0.1)


def test_first_order_response_has_no_overshoot_and_step_info_agrees():
    t = np.arange(0.0, T_STEP + 1500.0, 1.0)
    tau = np.maximum(t - T_STEP, 0)
    y = 290.0 + 4.0 * (1 - np.exp(-tau / 120.0))
    r = np.where(t >= T_STEP, 294.0, 290.0)
    kpis = compute_kpis(t, r, y, np.zeros_like(t), t_step=T_STEP)
    info = step_info_reference(t, y, 290.0, 294.0, 0.05)
    assert kpis["overshoot"] == 0.0 == info["Overshoot"]
    assert kpis["rise_time"] == info["RiseTime"]
    # Hand: 10 % at 120 ln(10/9) = 12.6 s -> first sample 13 s; 90 % at 120 ln 10 = 276.3 s
    # -> 277 s; 5 % band entered at 120 ln 20 = 359.5 s -> 360 s.
    assert kpis["rise_time"] == 277.0 - 13.0
    assert kpis["settling_time"] == 360.0


def test_trajectory_that_starts_at_the_step_uses_r_before():
    t, r, y, u = second_order(291.5, 297.0)
    window = t >= T_STEP
    with_history = compute_kpis(t, r, y, u, t_step=T_STEP)
    from_step = compute_kpis(
        t[window], r[window], y[window], u[window], t_step=T_STEP, r_before=291.5
    )
    assert from_step == with_history
    # Without r_before, y at the step (the steady state, here = r0) stands in for it.
    derived = compute_kpis(t[window], r[window], y[window], u[window], t_step=T_STEP)
    assert derived["rise_time"] == with_history["rise_time"]


# -- NaN cases -----------------------------------------------------------------------------------


def test_response_that_never_reaches_90_percent_has_nan_rise_and_settling_time():
    t = np.arange(0.0, 600.0)
    y = 290.0 + 2.0 * (1 - np.exp(-t / 50.0))  # ends at 50 % of a 4 K step
    r = np.full_like(t, 294.0)
    kpis = compute_kpis(t, r, y, np.zeros_like(t), t_step=0.0, r_before=290.0)
    assert math.isnan(kpis["rise_time"])
    assert math.isnan(kpis["settling_time"])
    assert kpis["overshoot"] == 0.0
    assert kpis["steady_state_error"] == pytest.approx(2.0, abs=1e-3)


def test_zero_step_gives_nan_step_metrics_but_integrals():
    t = np.arange(0.0, 100.0)
    r = np.full_like(t, 293.0)
    y = r - 0.5
    kpis = compute_kpis(t, r, y, np.zeros_like(t), t_step=10.0)
    for name in ("rise_time", "settling_time", "overshoot"):
        assert math.isnan(kpis[name]), name
    assert kpis["iae"] == pytest.approx(0.5 * 89)


def test_nan_in_y_makes_the_error_kpis_nan_and_keeps_the_actuator_metrics():
    t = np.arange(0.0, 20.0)
    r = np.full_like(t, 1.0)
    y = np.zeros_like(t)
    y[7] = np.nan
    u = np.linspace(0.0, 19.0, 20)
    kpis = compute_kpis(t, r, y, u, t_step=0.0)
    for name in KPI_NAMES + ("rise_time", "settling_time", "overshoot", "steady_state_error"):
        assert math.isnan(kpis[name]), name
    assert kpis["actuator_travel"] == 19.0


def test_window_with_fewer_than_two_samples_is_all_nan():
    t = np.arange(0.0, 10.0)
    kpis = compute_kpis(t, t, t, t, t_step=9.0)
    assert set(kpis) == set(ALL_NAMES)
    assert all(math.isnan(v) for v in kpis.values())


def test_settling_time_is_nan_when_the_last_sample_is_outside_the_band():
    t = np.arange(0.0, 50.0)
    y = np.where(t < 49, 1.0, 0.8)  # jumps out of the 5 % band at the very end
    r = np.ones_like(t)
    kpis = compute_kpis(t, r, y, np.zeros_like(t), t_step=0.0, r_before=0.0)
    assert math.isnan(kpis["settling_time"])
    assert kpis["rise_time"] == 0.0


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="one length"):
        compute_kpis(np.arange(5.0), np.zeros(5), np.zeros(4), np.zeros(5), t_step=0.0)


# -- steady state and actuator metrics by hand ----------------------------------------------------


def test_steady_state_error_is_the_mean_over_the_last_5_percent():
    t = np.arange(0.0, 101.0)  # tau 0..100: last 5 % = tau 95..100, six samples
    r = np.full_like(t, 10.0)
    y = r - t  # e = tau
    kpis = compute_kpis(t, r, y, np.zeros_like(t), t_step=0.0)
    assert kpis["steady_state_error"] == pytest.approx(97.5)


U_HAND = np.array([50.0, 60.0, 60.0, 55.0, 55.0 + 1e-8, 70.0, 100.0, 100.0, 100.0])


def test_actuator_metrics_by_hand():
    # du = [10, 0, -5, 1e-8, 15 - 1e-8, 30, 0, 0]: travel 60; the 1e-8 move is below
    # 1e-6 * 100 and dropped, signs + - + + -> 2 reversals; u = 100 on samples 6 and 7 (their
    # intervals up to the next sample): 2 s; the last sample has no interval in the window.
    t = np.arange(0.0, 9.0)
    zeros = np.zeros_like(t)
    kpis = compute_kpis(t, zeros, zeros, U_HAND, t_step=0.0)
    assert kpis["actuator_travel"] == pytest.approx(60.0, abs=1e-12)
    assert kpis["reversals"] == 2.0
    assert kpis["saturation_time"] == 2.0


def test_the_move_at_the_step_counts_from_u_before():
    # u_before = 70: a first move of -20, signs - + - + + -> 3 reversals, travel 80.
    t = np.arange(0.0, 9.0)
    zeros = np.zeros_like(t)
    kpis = compute_kpis(t, zeros, zeros, U_HAND, t_step=0.0, u_before=70.0)
    assert kpis["actuator_travel"] == pytest.approx(80.0, abs=1e-12)
    assert kpis["reversals"] == 3.0
    # The same through a sample before the window.
    t2 = np.arange(-1.0, 9.0)
    z2 = np.zeros_like(t2)
    assert compute_kpis(t2, z2, z2, np.r_[70.0, U_HAND], t_step=0.0) == kpis


def test_saturation_tolerance_at_the_lower_limit():
    # 1e-9 * 100 = 1e-7: u = 1e-8 counts as at u_min, u = 1e-6 does not.
    t = np.array([0.0, 1.0, 3.0, 6.0])
    u = np.array([1e-8, 1e-6, 0.0, 0.0])
    zeros = np.zeros_like(t)
    kpis = compute_kpis(t, zeros, zeros, u, t_step=0.0)
    assert kpis["saturation_time"] == 1.0 + 3.0
