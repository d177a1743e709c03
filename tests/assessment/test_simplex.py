"""The bounded Nelder-Mead search against scipy's implementation of the same method, and
against known minima."""

import numpy as np
import pytest
from scipy import optimize

from assessment.reference import simplex


def rosenbrock(x):
    return float(optimize.rosen(x))


def initial_simplex(x0, size):
    n = len(x0)
    return np.vstack([x0] + [x0 + size * np.eye(n)[i] for i in range(n)])


@pytest.mark.parametrize("adaptive", [False, True])
@pytest.mark.parametrize(
    ("n", "hi"),
    [(2, 2.0), (3, 2.0), (3, 0.7)],  # hi = 0.7 cuts the minimum at (1, 1, 1): a bound is active
)
def test_visits_the_same_points_as_scipys_nelder_mead(adaptive, n, hi):
    x0 = np.full(n, 0.2)
    start = initial_simplex(x0, 0.1)
    theirs, ours = [], []
    optimize.minimize(
        lambda x: (theirs.append(x.copy()), rosenbrock(x))[1],
        x0,
        method="Nelder-Mead",
        bounds=[(-2.0, hi)] * n,
        options={
            "initial_simplex": start,
            "maxfev": 300,
            "xatol": 1e-8,
            "fatol": 1e-8,
            "adaptive": adaptive,
        },
    )
    res = simplex.minimize(
        lambda x: (ours.append(x.copy()), rosenbrock(x))[1],
        start,
        lo=np.full(n, -2.0),
        hi=np.full(n, hi),
        maxfev=300,
        xatol=1e-8,
        fatol=1e-8,
        adaptive=adaptive,
    )
    assert len(ours) == len(theirs) == res.nfev
    np.testing.assert_allclose(np.array(ours), np.array(theirs), rtol=0, atol=1e-12)


def test_a_quadratic_converges_to_its_minimum_and_stops_by_tolerance():
    target = np.array([0.3, 0.7])
    res = simplex.minimize(
        lambda x: float(np.sum((x - target) ** 2)),
        initial_simplex(np.array([0.6, 0.4]), 0.1),
        lo=np.zeros(2),
        hi=np.ones(2),
        maxfev=1000,
        xatol=1e-6,
        fatol=1e-12,
    )
    assert res.converged and res.nfev < 1000
    np.testing.assert_allclose(res.x, target, atol=1e-5)


def test_a_minimum_outside_the_box_ends_on_its_face_within_the_budget():
    calls = []

    def f(x):
        calls.append(x.copy())
        return float(np.sum((x - np.array([2.0, 0.5])) ** 2))

    res = simplex.minimize(
        f, initial_simplex(np.array([0.2, 0.2]), 0.1), lo=np.zeros(2), hi=np.ones(2), maxfev=60
    )
    assert res.nfev == len(calls) <= 60
    assert all(np.all((c >= 0) & (c <= 1)) for c in calls)
    np.testing.assert_allclose(res.x, [1.0, 0.5], atol=0.02)
