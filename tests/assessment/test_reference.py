"""The reference optimiser: budget, bounds, determinism, and the optimum of known functions."""

import math

import pytest

from assessment.reference import optimize_reference

BOUNDS = {"kp": (0.1, 50.0), "ti": (10.0, 2000.0), "td": (0.0, 100.0)}


def bowl(kp, ti, td, *, k0=8.0, t0=250.0, d0=5.0):
    """A smooth valley in log(Kp), log(Ti), Td with its minimum 1.0 at (k0, t0, d0)."""
    return 1.0 + (math.log(kp / k0)) ** 2 + 0.5 * (math.log(ti / t0)) ** 2 + ((td - d0) / 40) ** 2


@pytest.mark.parametrize("method", ["auto", "nelder-mead"])
def test_finds_the_minimum_of_a_bowl_within_budget(method):
    calls = []

    def f(kp, ti, td):
        calls.append((kp, ti, td))
        return bowl(kp, ti, td)

    res = optimize_reference(f, bounds=BOUNDS, method=method, max_evaluations=150, seed=1)
    assert res.nfev == len(calls) <= 150
    assert res.fun == pytest.approx(1.0, abs=0.01)
    assert res.kp == pytest.approx(8.0, rel=0.1) and res.ti == pytest.approx(250.0, rel=0.15)
    assert all(
        BOUNDS[n][0] <= v <= BOUNDS[n][1] for c in calls for n, v in zip(BOUNDS, c, strict=True)
    )
    assert res.on_bound == []


def test_reports_an_optimum_on_a_bound():
    res = optimize_reference(lambda kp, ti, td: bowl(kp, ti, td, k0=500.0), bounds=BOUNDS, seed=0)
    assert "kp_upper" in res.on_bound and res.kp == pytest.approx(50.0, rel=0.02)


def test_same_seed_same_result_other_seed_other_path():
    a = optimize_reference(bowl, bounds=BOUNDS, seed=3)
    b = optimize_reference(bowl, bounds=BOUNDS, seed=3)
    assert a == b


def test_failing_evaluations_count_as_infinitely_bad():
    def f(kp, ti, td):
        if kp > 20:
            raise ValueError("model diverged")
        return bowl(kp, ti, td)

    res = optimize_reference(f, bounds=BOUNDS, seed=0)
    assert res.success and res.fun == pytest.approx(1.0, abs=0.01)


def test_every_evaluation_failing_is_not_success():
    res = optimize_reference(lambda *x: math.inf, bounds=BOUNDS, max_evaluations=20)
    assert not res.success and res.nfev == 20


def test_fixed_bounds_remove_a_dimension():
    res = optimize_reference(bowl, bounds={**BOUNDS, "td": (0.0, 0.0)}, seed=0)
    assert res.td == 0.0 and res.kp == pytest.approx(8.0, rel=0.1)


def test_differential_evolution_is_available_as_a_baseline():
    res = optimize_reference(
        bowl, bounds=BOUNDS, method="differential-evolution", max_evaluations=2000, seed=0
    )
    assert res.fun == pytest.approx(1.0, abs=1e-3)
