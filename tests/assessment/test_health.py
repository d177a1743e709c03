"""Loop health figures against signals whose answer is known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from assessment.measured.health import HealthOptions, loop_health, setpoint_steps

H = 60.0  # s, the trend's grid
WEEK = 7 * 24 * 3600.0


def grid(span: float = WEEK, h: float = H) -> np.ndarray:
    return np.arange(0.0, span, h)


def test_constant_offset_gives_that_error_and_no_oscillation():
    t = grid()
    r = np.full(t.size, 21.0)
    y = r - 0.3
    h = loop_health(t, y, r, np.full(t.size, 40.0), options=HealthOptions(band=0.5))
    assert h.mean_abs_error == pytest.approx(0.3)
    assert h.mean_error == pytest.approx(0.3)
    assert h.outside_band == 0.0
    assert h.oscillation_index == 0.0 and not h.oscillating
    assert h.reversals_per_hour == 0.0 and h.travel == 0.0 and h.saturated == 0.0
    assert h.hours == pytest.approx(t.size * H / 3600.0)


def test_sine_error_mean_and_share_outside_band_follow_the_closed_forms():
    # e = A sin(w t) over whole periods: mean |e| = 2A/pi; share |e| > b = 1 - 2/pi asin(b/A).
    amplitude, band, period = 2.0, 1.0, 1200.0
    t = np.arange(0.0, 200 * period, 1.0)
    e = amplitude * np.sin(2 * np.pi * t / period + 0.1)
    r = np.full(t.size, 20.0)
    h = loop_health(t, r - e, r, options=HealthOptions(band=band))
    assert h.mean_abs_error == pytest.approx(2 * amplitude / np.pi, rel=1e-4)
    assert h.outside_band == pytest.approx(1 - 2 / np.pi * math.asin(band / amplitude), abs=1e-3)


def test_sustained_oscillation_fills_the_time_with_loads():
    amplitude, period, phase = 1.5, 1800.0, 0.7
    t = grid()
    r = np.full(t.size, 21.0)
    y = r - amplitude * np.sin(2 * np.pi * t / period + phase)
    h = loop_health(t, y, r, options=HealthOptions(band=0.5))
    # crossings where the phase is a multiple of pi: between the first and the last every
    # half-cycle is a load (amplitude 1.5 > 0.5)
    first = (np.pi - phase) / (2 * np.pi) * period
    n_half = int((2 * np.pi * t[-1] / period + phase) // np.pi) - 1
    last = first + n_half * period / 2
    assert h.loads_per_hour * h.hours == pytest.approx(n_half)
    assert h.oscillation_index == pytest.approx((last - first) / (t.size * H), abs=1e-6)
    assert h.oscillating


def test_oscillation_smaller_than_the_amplitude_gives_no_loads():
    t = grid()
    r = np.full(t.size, 21.0)
    y = r - 0.4 * np.sin(2 * np.pi * t / 1800.0 + 0.3)
    h = loop_health(t, y, r, options=HealthOptions(band=0.5))
    assert h.oscillation_index == 0.0 and h.loads_per_hour == 0.0 and not h.oscillating


def test_long_offsets_of_one_sign_are_no_oscillation():
    # a day/night square wave of the error (16 h and 8 h halves) is a held offset
    t = grid()
    hour = (t / 3600.0) % 24.0
    e = np.where((hour >= 6) & (hour < 22), 2.0, -2.0)
    r = np.full(t.size, 21.0)
    h = loop_health(t, r - e, r, options=HealthOptions(band=0.5, max_half_period=3600.0))
    assert h.oscillation_index == 0.0 and h.loads_per_hour == 0.0
    # the same with the limit above the halves: every complete half-cycle is a load
    h = loop_health(t, r - e, r, options=HealthOptions(band=0.5, max_half_period=20 * 3600.0))
    assert h.loads_per_hour * h.hours == pytest.approx(13)  # 14 crossings in the week


def test_triangle_output_reverses_twice_a_period_with_its_travel():
    # u rises 20 -> 80 and falls back over each period: 2n - 1 reversals, 120 % travel a period
    period, n = 3600.0, 24
    t = np.arange(0.0, n * period + H / 2, H)
    phase = (t % period) / period
    u = 20.0 + 60.0 * np.where(phase < 0.5, 2 * phase, 2 - 2 * phase)
    r = np.full(t.size, 21.0)
    h = loop_health(t, r, r, u, options=HealthOptions(deadband=2.0))
    hours = t.size * H / 3600.0
    assert h.reversals_per_hour == pytest.approx((2 * n - 1) / hours)
    assert h.travel == pytest.approx(120.0 * n)
    assert h.travel_per_hour == pytest.approx(120.0 * n / hours)


def test_saturated_shares_count_the_samples_at_each_limit():
    t = grid(1000 * H)
    u = np.full(t.size, 50.0)
    u[:300] = 100.0
    u[300:400] = 0.2  # within the 0.5 % tolerance of 0
    r = np.full(t.size, 21.0)
    h = loop_health(t, r, r, u)
    assert h.saturated_high == pytest.approx(0.3)
    assert h.saturated_low == pytest.approx(0.1)
    assert h.saturated == pytest.approx(0.4)


def first_order_steps(tau: float, *, size: float = 2.0, every: float = 4 * 3600.0):
    """Setpoint steps of ``size`` every ``every`` s, y following with time constant tau."""
    t = np.arange(0.0, 2 * 24 * 3600.0, 10.0)
    r = 20.0 + size * ((t // every) % 2)
    y = np.empty_like(t)
    y[0] = r[0]
    a = math.exp(-10.0 / tau)
    for k in range(1, t.size):  # exact discretisation of a first-order lag to held r
        y[k] = a * y[k - 1] + (1 - a) * r[k - 1]
    return t, y, r


def test_rise_time_of_a_first_order_response_is_tau_ln9():
    tau = 300.0
    t, y, r = first_order_steps(tau)
    h = loop_health(t, y, r, options=HealthOptions(band=0.5, step_hold=3600.0))
    assert h.n_steps == 11  # steps at every 4 h of 48 h, the last one holding long enough
    assert h.unreached == 0
    # y reaches a fraction f of the step one sample after tau*ln(1/(1-f)): grid resolution 10 s
    assert h.rise_time == pytest.approx(tau * math.log(9), abs=10.0)
    assert all(s["overshoot"] == 0.0 for s in h.steps)


def test_sluggish_response_does_not_reach_90_percent_within_the_hold():
    t, y, r = first_order_steps(3000.0)  # 90 % after 6900 s > the 1 h hold
    h = loop_health(t, y, r, options=HealthOptions(band=0.5, step_hold=3600.0))
    assert h.n_steps > 0 and h.unreached == h.n_steps and h.rise_time is None


def test_setpoint_steps_are_the_jumps_at_least_step_min():
    r = np.array([20, 20, 21, 21, 21.1, 19, 19])
    assert setpoint_steps(r, step_min=1.0).tolist() == [2, 5]


def test_a_gap_splits_the_trend_and_its_samples_do_not_count():
    t = grid(2000 * H)
    r = np.full(t.size, 21.0)
    y = r - 1.0
    y[:1000] = r[:1000] - 0.2
    whole = loop_health(t, y, r)
    y_gap = y.copy()
    y_gap[500:1500] = np.nan  # half of each part cut out
    h = loop_health(t, y_gap, r)
    assert h.coverage == pytest.approx(0.5)
    assert h.mean_abs_error == pytest.approx(whole.mean_abs_error)  # 0.6 both ways
    assert h.outside_band == pytest.approx(0.5)


def test_no_valid_sample_gives_no_figures():
    t = grid(10 * H)
    h = loop_health(t, np.full(t.size, np.nan), np.full(t.size, 21.0))
    assert h.hours == 0.0 and h.mean_abs_error is None and not h.oscillating


@pytest.mark.parametrize("field", ["band", "deadband", "step_hold", "max_half_period"])
def test_bad_options_are_named(field):
    with pytest.raises(ValueError, match=field):
        HealthOptions(**{field: 0.0})
