"""Brent's method against closed-form roots and against scipy's brentq, step by step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from assessment.loop.brent import brentq


def test_brentq_finds_a_closed_form_root_within_its_tolerance():
    calls = []

    def f(x: float) -> float:
        calls.append(x)
        return x**3 - 2.0

    root = brentq(f, 0.0, 3.0, xtol=1e-10)
    assert abs(root - 2.0 ** (1 / 3)) < 1e-10
    assert len(calls) < 20  # superlinear, not bisection's 35 steps
    # tanh(x - 0.3) = 0.5 at x = 0.3 + atanh(0.5); a bracket given high to low works too
    assert brentq(lambda x: math.tanh(x - 0.3) - 0.5, 4.0, -1.0) == pytest.approx(
        0.3 + math.atanh(0.5), abs=1e-11
    )


def test_brentq_steps_exactly_as_scipys_brentq():
    optimize = pytest.importorskip("scipy.optimize")
    functions = [
        lambda x: x**3 - 2.0,
        lambda x: math.exp(x) - 3.0,
        lambda x: (x - 0.7) ** 3,
        lambda x: math.atan(20.0 * (x - 0.123)),
        lambda x: x - 1.5 if x < 1.2 else x * x - 1.7,  # a kink and a jump
    ]
    rng = np.random.default_rng(3)
    for f in functions:
        for _ in range(40):
            a, b = rng.uniform(-3.0, 0.1), rng.uniform(1.5, 4.0)
            xtol = 10.0 ** rng.uniform(-12.0, -3.0)
            calls = []
            try:
                expected, info = optimize.brentq(f, a, b, xtol=xtol, full_output=True)
            except RuntimeError:  # too tight a tolerance for the flat cube: neither converges
                with pytest.raises(RuntimeError):
                    brentq(f, a, b, xtol=xtol)
                continue
            root = brentq(lambda x, f=f, c=calls: c.append(x) or f(x), a, b, xtol=xtol)
            assert root == expected and len(calls) == info.function_calls


def test_brentq_returns_a_zero_end_and_refuses_a_bracket_without_sign_change():
    assert brentq(lambda x: x - 1.0, 1.0, 2.0) == 1.0
    assert brentq(lambda x: x - 2.0, 1.0, 2.0) == 2.0
    with pytest.raises(ValueError, match="different signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(RuntimeError, match="did not converge"):
        brentq(lambda x: x**3 - 2.0, 0.0, 3.0, maxiter=2)
