"""Sensitivity screening: Morris elementary effects and one-at-a-time against closed forms, and
on the synthetic reheater, where the weakly identifiable pipe heat loss ranks last."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from assessment.errors import ConfigError
from assessment.measured import screening
from assessment.measured.calibration import calibrate
from assessment.measured.calibration_config import load_calibration
from assessment.measured.synthetic import reheater_problem

# f(x) = A x1 + B x2 + C x1 x2 on [0, 1]^3 (x3 has no effect). f is linear in x1, so every
# elementary effect of x1 is exactly A + C x2 (x2 at the grid level it holds when x1 moves),
# of x2 exactly B + C x1. Over random Morris paths on p = 4 levels the level a tuner holds is
# uniform on {0, 1/3, 2/3, 1}: mean 1/2, variance 5/36. With A, B > 0 and C > 0 every effect
# is positive, so mu* = A + C/2 and sigma = C sqrt(5/36) (x2: B + C/2 and the same sigma).
A, B, C = 2.0, 0.5, 1.2
LEVEL_SD = math.sqrt(5.0 / 36.0)


def linear_with_interaction(x: np.ndarray) -> np.ndarray:
    return np.array([A * x[0] + B * x[1] + C * x[0] * x[1]])


def test_morris_paths_move_each_tuner_once_by_delta_on_the_grid():
    rng = np.random.default_rng(1)
    points, moves = screening.trajectory(5, 4, rng)
    assert points.shape == (6, 5)
    assert sorted(i for i, _ in moves) == list(range(5))
    assert all(abs(d) == pytest.approx(2.0 / 3.0) for _, d in moves)
    grid = np.arange(4) / 3.0
    assert np.all(np.isclose(points[:, :, None], grid).any(axis=2))
    steps = np.diff(points, axis=0)
    assert np.all(np.count_nonzero(np.abs(steps) > 1e-12, axis=1) == 1)


def test_morris_of_linear_and_interaction_terms_has_the_closed_form_mu_star_and_sigma():
    r = 400
    out = screening.morris(linear_with_interaction, 3, trajectories=r, levels=4, seed=7)
    assert out["simulations"] == r * 4 and out["failed"] == 0
    mu1, mu2, mu3 = out["mu_star"]
    s1, s2, s3 = out["sigma"]
    # sample mean of r effects whose spread is C * LEVEL_SD: four standard errors
    tol = 4 * C * LEVEL_SD / math.sqrt(r)
    assert mu1 == pytest.approx(A + C / 2, abs=tol)
    assert mu2 == pytest.approx(B + C / 2, abs=tol)
    assert s1 == pytest.approx(C * LEVEL_SD, rel=0.15)
    assert s2 == pytest.approx(C * LEVEL_SD, rel=0.15)
    assert (mu3, s3) == (0.0, 0.0)


def test_morris_of_a_linear_function_is_exact():
    # f = -3 x1 + 0.5 x2: each effect is the slope, mu* its magnitude, sigma 0
    out = screening.morris(lambda x: np.array([-3.0 * x[0] + 0.5 * x[1]]), 2, trajectories=5)
    assert out["mu_star"] == pytest.approx([3.0, 0.5], abs=1e-12)
    assert out["sigma"] == pytest.approx([0.0, 0.0], abs=1e-12)


def test_morris_of_a_vector_output_takes_the_norm_of_the_change():
    out = screening.morris(lambda x: np.array([3.0 * x[0], 4.0 * x[0]]), 1, trajectories=4)
    assert out["mu_star"] == pytest.approx([5.0])


def test_morris_is_deterministic_for_a_seed_and_differs_for_another():
    one = screening.morris(linear_with_interaction, 3, trajectories=6, seed=3)
    two = screening.morris(linear_with_interaction, 3, trajectories=6, seed=3)
    other = screening.morris(linear_with_interaction, 3, trajectories=6, seed=4)
    assert one == two and one["mu_star"] != other["mu_star"]


def test_one_at_a_time_is_the_change_between_the_bounds_at_the_point():
    out = screening.one_at_a_time(linear_with_interaction, [0.25, 0.5, 0.9])
    # x1 from 0 to 1 at x2 = 0.5: A + C * 0.5; x2 at x1 = 0.25: B + C * 0.25
    assert out["mu_star"] == pytest.approx([A + 0.5 * C, B + 0.25 * C, 0.0])
    assert out["sigma"] == [None, None, None] and out["simulations"] == 6


def test_failed_simulations_are_counted_and_rank_last():
    def f(x):
        return None if x[1] > 0.5 else np.array([x[0]])

    out = screening.one_at_a_time(f, [0.0, 0.0])
    rows = screening.ranking(["a", "b"], out)
    assert out["failed"] == 1
    assert [(r["name"], r["rank"], r["mu_star"]) for r in rows] == [("a", 1, 1.0), ("b", 2, None)]


def test_ranking_and_drop_threshold():
    rows = screening.ranking(["x", "y", "z"], {"mu_star": [0.2, 1.0, 0.01], "sigma": [0, 0, 0]})
    assert [r["name"] for r in rows] == ["y", "x", "z"]
    assert [r["relative"] for r in rows] == pytest.approx([1.0, 0.2, 0.01])
    assert screening.below(rows, None) == []
    assert screening.below(rows, 0.05) == ["z"]


def test_odd_levels_are_refused():
    with pytest.raises(ValueError, match="even"):
        screening.grid_delta(3)


# -- on the synthetic reheater -------------------------------------------------------------------

HOURS = 12.0


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    return reheater_problem(tmp_path_factory.mktemp("screening"), hours=HOURS)


def thermal_only(problem, screening_options) -> dict:
    """The thermal class alone, its three tuners, a budget of one simulation for the fit."""
    config = copy.deepcopy(problem["config"])
    config["classes"] = config["classes"][1:]
    config["tuners"] = [t for t in config["tuners"] if t["name"] != "V_flow_max"]
    config["goals"] = [g for g in config["goals"] if g["name"] != "flow"]
    config["screening"] = screening_options
    config["max_evaluations"] = 1
    return config


@pytest.mark.slow
@pytest.mark.parametrize("method", ["morris", "one_at_a_time"])
def test_the_weakly_identifiable_pipe_loss_ranks_last(problem, method):
    setup = load_calibration(thermal_only(problem, {"method": method, "trajectories": 6}))
    result = calibrate(setup)
    rows = result["screening"]
    assert [r["name"] for r in rows][-1] == "UA_pipe"
    assert {r["rank"] for r in rows} == {1, 2, 3}
    k = 3
    expected = 6 * (k + 1) if method == "morris" else 2 * k
    assert all(r["simulations"] == expected and r["method"] == method for r in rows)
    stage = result["stages"][0]
    assert stage["screening"]["simulations"] == expected
    if method == "morris":
        assert all(r["sigma"] is not None and r["sigma"] >= 0 for r in rows)


@pytest.mark.slow
def test_a_tuner_below_the_drop_threshold_is_not_fitted(problem):
    # one-at-a-time over 6 h: UA_pipe's mu* is about 8 % of Q_nom's, tau_air_sensor's 27 %
    options = {"method": "one_at_a_time", "drop_below": 0.15}
    setup = load_calibration(thermal_only(problem, options))
    result = calibrate(setup)
    stage = result["stages"][0]
    rows = {r["name"]: r for r in result["screening"]}
    dropped = [n for n, r in rows.items() if r["relative"] < 0.15]
    assert stage["screened_out"] == dropped == ["UA_pipe"]
    assert stage["tuners"] == ["Q_nom", "tau_air_sensor"]
    for name in dropped:
        p = result["parameters"][name]
        assert name not in stage["tuners"]
        assert p["value"] == p["start"] and p["identifiable"] is False
        assert "screened out" in p["reason"]


def test_screening_off_leaves_no_ranking(problem):
    config = thermal_only(problem, False)
    config["tuners"] = config["tuners"][:1]
    config["classes"][0]["tuners"] = [config["tuners"][0]["name"]]
    result = calibrate(load_calibration(config))
    assert result["screening"] is None and result["stages"][0]["screening"] is None


def test_odd_levels_in_the_config_are_named(problem):
    with pytest.raises(ConfigError) as info:
        load_calibration(thermal_only(problem, {"levels": 3}))
    assert [i.pointer for i in info.value.issues] == ["/screening/levels"]
