"""The reference optimiser: budget, bounds, determinism, and the optimum of known functions."""

import math

import pytest

from assessment.reference import search as reference
from assessment.reference.search import optimize_reference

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


EDGE = 8.0


def cliff(kp, ti, td, *, below=4.0, above=5.0, step=0.5):
    """Two bowls split at Kp = EDGE, the kick edge: below it a bowl around Kp = ``below``,
    lifted by ``step``; above it one around ``above`` (at or below the edge: the optimum is then
    the edge itself). The same shape as the KPI of a clamping PID at its kick edge."""
    k0 = below if kp < EDGE else above
    lift = step if kp < EDGE else 0.0
    return bowl(kp, ti, td, k0=k0, t0=60.0, d0=0.0) + lift


def test_an_optimum_on_the_kick_edge_is_found_on_the_edge():
    # Closed form: above the edge the bowl rises with Kp, so the optimum is Kp = EDGE (just
    # above), Ti = 60, Td = 0, value 1 + log(EDGE / 5)^2.
    expected = 1.0 + math.log(EDGE / 5.0) ** 2
    res = optimize_reference(
        cliff, bounds=BOUNDS, max_evaluations=150, seed=3, hints=[(5.0, 60.0, 0.0)], kp_edge=EDGE
    )
    assert res.nfev <= 150
    assert EDGE <= res.kp <= EDGE * 1.001
    assert res.ti == pytest.approx(60.0, rel=0.03)
    assert res.fun == pytest.approx(expected, rel=1e-3)


def test_the_saturating_side_of_the_edge_is_searched_from_a_start_below_it():
    # The start lies in the lifted bowl below the edge, whose minimum (1.5 at Kp = 4) is a
    # local one: the optimum, 1.0 at Kp = 12, lies above the edge.
    res = optimize_reference(
        lambda kp, ti, td: cliff(kp, ti, td, above=12.0),
        bounds=BOUNDS,
        max_evaluations=150,
        seed=3,
        hints=[(4.0, 60.0, 0.0)],
        kp_edge=EDGE,
    )
    assert res.kp == pytest.approx(12.0, rel=0.05)
    assert res.fun == pytest.approx(1.0, abs=2e-3)


def test_an_edge_outside_the_bounds_changes_nothing():
    plain = optimize_reference(bowl, bounds=BOUNDS, seed=2)
    outside = optimize_reference(bowl, bounds=BOUNDS, seed=2, kp_edge=80.0)
    assert outside == plain


def two_valleys(kp, ti, td):
    """Two valleys in Ti: a local one around Ti = 600 s (value 1.3), the optimum around Ti = 40 s
    (value 1.0), as in the KPI of the reheater's valve loop."""
    slow = bowl(kp, ti, td, k0=4.0, t0=600.0, d0=20.0) + 0.3
    fast = bowl(kp, ti, td, k0=4.0, t0=40.0, d0=20.0)
    return min(slow, fast)


def test_a_second_valley_in_ti_is_found_from_a_start_in_the_first():
    res = optimize_reference(
        two_valleys, bounds=BOUNDS, max_evaluations=150, seed=0, hints=[(4.0, 600.0, 20.0)]
    )
    assert res.ti == pytest.approx(40.0, rel=0.1)
    assert res.fun == pytest.approx(1.0, abs=5e-3)


@pytest.mark.parametrize("method", ["auto", "nelder-mead"])
def test_the_message_says_whether_the_search_converged_or_ran_out(method):
    bounds = {"kp": (0.1, 10.0), "ti": (10.0, 1000.0), "td": (0.0, 60.0)}
    short = optimize_reference(bowl, bounds=bounds, method=method, max_evaluations=20)
    assert short.nfev <= 20  # a simplex may stop one short of it, as the search did with 149
    assert short.message == (
        f"stopped at its budget of 20 simulations ({short.nfev} run) before the last simplex "
        "converged"
    )
    ample = optimize_reference(bowl, bounds=bounds, method=method, max_evaluations=3000)
    assert ample.nfev < 3000 and ample.message.endswith("converged")
    assert not ample.message.startswith("stopped")


def curved_valley(kp, ti, td):
    """A narrow curved valley (Rosenbrock's, in log Kp and log Ti) with its minimum 1.0 at
    Kp = 8 e^0.5, Ti = 250 e^0.25, Td = 5: a simplex creeps along it, gaining at each restart."""
    x, y = math.log(kp / 8.0), math.log(ti / 250.0)
    return 1.0 + (0.5 - x) ** 2 + 50.0 * (y - x * x) ** 2 + ((td - 5.0) / 40.0) ** 2


def _calls(f, **options):
    calls = []

    def g(kp, ti, td):
        calls.append((kp, ti, td))
        return f(kp, ti, td)

    return optimize_reference(g, bounds=BOUNDS, seed=2, **options), calls


def test_past_its_budget_the_search_polishes_on_while_it_gains():
    plain, plain_calls = _calls(curved_valley, max_evaluations=40)
    ext, ext_calls = _calls(curved_valley, max_evaluations=40, stall=20)
    # up to the budget the same points in the same order, then more
    assert ext_calls[: len(plain_calls)] == plain_calls
    assert 40 < len(ext_calls) <= reference.EXTEND * 40
    assert plain.fun > 1.05 and ext.fun == pytest.approx(1.0, abs=1e-3)
    assert "polished on while it gained" in ext.message
    assert (
        optimize_reference(curved_valley, bounds=BOUNDS, seed=2, max_evaluations=40, stall=20)
        == ext
    )


def test_the_polish_past_the_budget_stops_once_it_stalls():
    # A floor at 1.2 the search reaches within its budget: past it nothing can gain, so the
    # polish stops after ``stall`` windows (each call here is one whole window) and one more.
    floor = 1.2

    def f(kp, ti, td):
        return max(bowl(kp, ti, td), floor)

    plain, plain_calls = _calls(f, max_evaluations=150)
    assert plain.fun == floor
    ext, ext_calls = _calls(f, max_evaluations=150, stall=7)
    assert ext.fun == floor
    assert len(plain_calls) < len(ext_calls) <= len(plain_calls) + 7 + 1
    assert "7 windows without a gain" in ext.message


def test_other_methods_have_no_polish_past_the_budget():
    for method in ("nelder-mead", "polish"):
        res, calls = _calls(
            curved_valley, max_evaluations=30, stall=10, method=method, hints=[(2.0, 100.0, 0.0)]
        )
        assert len(calls) <= 30
