"""DOE samplers: strata, bounds, reproducibility, discrepancy, the grid by hand."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.stats import qmc

from assessment.doe.samplers import METHODS, grid_levels, sample, sample_grid, sample_lhs

# setpoint.initial, setpoint.final (K), disturbance (K): the paper's Table 3.
BOUNDS = np.array([[290.0, 298.0], [290.0, 298.0], [285.0, 295.0]])


@pytest.mark.parametrize("n", [1, 7, 20, 100])
def test_lhs_puts_exactly_one_point_in_each_stratum_of_every_dimension(n):
    x = sample_lhs(n, BOUNDS, seed=3)
    assert x.shape == (n, 3)
    lo, hi = BOUNDS[:, 0], BOUNDS[:, 1]
    strata = np.floor((x - lo) / (hi - lo) * n).astype(int)
    for j in range(3):
        assert sorted(strata[:, j]) == list(range(n)), f"dimension {j}"


@pytest.mark.parametrize("method", METHODS)
def test_every_method_stays_inside_the_bounds(method):
    x = sample(method, 50, BOUNDS, seed=1)
    assert np.all(x >= BOUNDS[:, 0]) and np.all(x <= BOUNDS[:, 1])


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_array(method):
    assert np.array_equal(sample(method, 20, BOUNDS, seed=5), sample(method, 20, BOUNDS, seed=5))


@pytest.mark.parametrize("method", ["lhs", "sobol", "halton", "random"])
def test_another_seed_another_array(method):
    assert not np.array_equal(sample(method, 20, BOUNDS, 5), sample(method, 20, BOUNDS, 6))


@pytest.mark.parametrize("method", ["sobol", "halton"])
@pytest.mark.parametrize("n", [64, 100])
def test_low_discrepancy_sequences_beat_random_points(method, n):
    # A property on fixed seeds (so deterministic): on the unit cube, every seed's sequence
    # has a lower centred L2 discrepancy than the best of five random sets.
    unit = np.array([[0.0, 1.0]] * 3)
    best_random = min(qmc.discrepancy(sample("random", n, unit, s)) for s in range(5))
    for seed in range(5):
        assert qmc.discrepancy(sample(method, n, unit, seed)) < best_random


def test_sobol_with_n_not_a_power_of_two_is_quiet_and_the_start_of_the_longer_sequence():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        x100 = sample("sobol", 100, BOUNDS, seed=2)
    x128 = sample("sobol", 128, BOUNDS, seed=2)
    assert np.array_equal(x100, x128[:100])


def test_grid_by_hand():
    # n = 9, d = 2 -> k = 3 levels including the bounds, last dimension fastest.
    x = sample_grid(9, np.array([[0.0, 1.0], [10.0, 20.0]]))
    expected = [
        [0, 10],
        [0, 15],
        [0, 20],
        [0.5, 10],
        [0.5, 15],
        [0.5, 20],
        [1, 10],
        [1, 15],
        [1, 20],
    ]
    assert x.tolist() == expected


@pytest.mark.parametrize(
    ("n", "d", "k"),
    [(9, 2, 3), (10, 2, 3), (27, 3, 3), (8, 3, 2), (3, 2, 1), (5, 1, 5), (64, 3, 4), (1000, 3, 10)],
)
def test_grid_levels(n, d, k):
    # floor(n ** (1/d)) with a guard: 64 ** (1/3) = 3.9999999999999996 and
    # 1000 ** (1/3) = 9.999999999999998 in floating point must still give 4 and 10.
    assert grid_levels(n, d) == k
    assert sample_grid(n, np.array([[0.0, 1.0]] * d)).shape == (k**d, d)


def test_grid_with_one_level_is_the_midpoint():
    x = sample("grid", 3, np.array([[0.0, 1.0], [10.0, 20.0]]), seed=0)
    assert x.tolist() == [[0.5, 15.0]]


@pytest.mark.parametrize("method", METHODS)
def test_no_varied_parameter_gives_n_empty_rows(method):
    assert sample(method, 4, np.empty((0, 2)), seed=0).shape == (4, 0)


@pytest.mark.parametrize("method", METHODS)
def test_equal_bounds_give_a_constant_column(method):
    bounds = np.array([[291.55, 291.55], [290.0, 298.0]])
    x = sample(method, 16, bounds, seed=0)
    assert np.all(x[:, 0] == 291.55)
    assert x[:, 1].min() >= 290.0 and x[:, 1].max() <= 298.0


def test_unknown_method_and_bad_bounds_raise():
    with pytest.raises(ValueError, match="unknown DOE method"):
        sample("taguchi", 4, BOUNDS, 0)
    with pytest.raises(ValueError, match="lower bound"):
        sample("lhs", 4, np.array([[2.0, 1.0]]), 0)
    with pytest.raises(ValueError, match=r"shape \(d, 2\)"):
        sample("lhs", 4, np.array([1.0, 2.0, 3.0, 4.0]), 0)
    with pytest.raises(ValueError, match="n must be"):
        sample("lhs", 0, BOUNDS, 0)
