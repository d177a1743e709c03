"""The oscillation detector and the reversal count against signals whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from assessment.advice.oscillation import count_reversals, detect_oscillation, half_cycles

T = np.arange(0.0, 10800.0 + 1.0, 1.0)  # a 3 h holdout window, 1 s steps


def test_a_half_cycle_of_a_sine_integrates_to_2a_over_omega():
    a, period = 1.5, 600.0
    w = 2 * np.pi / period
    ends, durations, iae = half_cycles(T, a * np.sin(w * T + 0.3))
    assert durations == pytest.approx(np.full(durations.size, period / 2), abs=1e-6)
    assert iae == pytest.approx(np.full(iae.size, 2 * a / w), rel=1e-4)  # int_0^pi/w a sin
    # crossings interpolate linearly between samples: within 1e-5 s here
    assert ends[0] == pytest.approx((np.pi - 0.3) / w + period / 2, abs=1e-5)


def test_a_sustained_sine_above_the_amplitude_oscillates():
    e = 0.5 * np.sin(2 * np.pi * T / 900.0)
    result = detect_oscillation(T, e, amplitude=0.2, count=4)
    assert result.oscillating
    # 5400 s of window hold 12 half-cycles of 450 s
    assert result.loads_in_window == 12
    assert result.amplitude == pytest.approx(0.5, rel=1e-3)


def test_a_sustained_sine_below_the_amplitude_does_not():
    e = 0.15 * np.sin(2 * np.pi * T / 900.0)
    assert not detect_oscillation(T, e, amplitude=0.2, count=4).oscillating


def test_a_decaying_oscillation_does_not():
    # decays by e each 1800 s: 2 K at the start, below 0.2 K long before the second half
    e = 2.0 * np.exp(-T / 1800.0) * np.sin(2 * np.pi * T / 600.0)
    result = detect_oscillation(T, e, amplitude=0.2, count=4)
    assert not result.oscillating and result.loads_total > 4


def test_a_step_response_with_one_overshoot_does_not():
    # second-order step response, damping 0.5: overshoot 16 %, decays within the first hour
    zeta, wn = 0.5, 2 * np.pi / 900.0
    wd = wn * np.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * T) * (np.cos(wd * T) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * T))
    e = 3.0 * (1 - y)  # a 3 K step
    assert e.min() == pytest.approx(-3.0 * 0.163, rel=1e-2)
    result = detect_oscillation(T, e, amplitude=0.2, count=4)
    assert not result.oscillating and result.loads_in_window == 0


def test_measurement_noise_does_not():
    rng = np.random.default_rng(3)
    e = rng.normal(0.0, 0.05, T.size)
    result = detect_oscillation(T, e, amplitude=0.2, count=4, min_half_period=10.0)
    assert not result.oscillating and result.loads_total == 0


def test_noise_chatter_shorter_than_the_minimum_half_period_is_no_load():
    e = np.where(np.arange(T.size) % 2 == 0, 1.0, -1.0)  # +-1 every second
    assert detect_oscillation(T, e, amplitude=0.2, count=4, min_half_period=10.0).loads_total == 0
    assert detect_oscillation(T, e, amplitude=0.2, count=4).oscillating


def test_reversals_are_counted_by_hand():
    # up to 10, down to 4, up to 9, down to 8.5 (a turn of 0.5: below the band), up to 12
    u = [0, 5, 10, 7, 4, 6, 9, 8.5, 12]
    assert count_reversals(u, deadband=1.0) == 2
    assert count_reversals(u, deadband=0.4) == 4


def test_a_converging_wiggle_inside_the_band_is_no_reversal():
    u = 50 + 20 * (1 - np.exp(-T / 300.0)) + 0.3 * np.sin(T / 20.0)
    assert count_reversals(u, deadband=1.0) == 0
    assert count_reversals(u, deadband=0.1) > 100
