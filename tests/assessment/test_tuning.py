"""Identification of a FOPDT model from a step response, and the tuning rules, against closed
forms, hand computations and the bundled FOPDT plant."""

import math

import numpy as np
import pytest

from assessment import pipeline
from assessment.config.loading import load_config
from assessment.loop.scenario import PreparedScenario
from assessment.reference import tuning


def fopdt_response(t, *, k, tau, dead, du):
    """The closed-form step response of K exp(-L s) / (T s + 1) to a step du at t = 0."""
    shifted = np.maximum(t - dead, 0.0)
    return k * du * (1.0 - np.exp(-shifted / tau))


@pytest.mark.parametrize(
    ("k", "tau", "dead", "du"), [(0.5, 120.0, 20.0, 20.0), (-2.0, 40.0, 5.0, -10.0)]
)
def test_the_two_point_method_recovers_a_fopdt_plant(k, tau, dead, du):
    t = np.arange(0.0, 1200.0 + 0.5, 0.5)
    model = tuning.fit_step_response(
        t, 300.0 + fopdt_response(t, k=k, tau=tau, dead=dead, du=du), du
    )
    assert model.gain == pytest.approx(k, rel=1e-3)
    assert model.time_constant == pytest.approx(tau, rel=0.01)
    assert model.dead_time == pytest.approx(dead, abs=0.5)


def test_a_first_order_plant_gets_a_dead_time_of_one_step():
    t = np.arange(0.0, 600.0 + 1.0, 1.0)
    model = tuning.fit_step_response(t, fopdt_response(t, k=1.0, tau=50.0, dead=0.0, du=5.0), 5.0)
    assert model.time_constant == pytest.approx(50.0, rel=0.02)
    assert model.dead_time == 1.0


def test_a_response_that_does_not_move_gives_no_model():
    t = np.arange(0.0, 100.0, 1.0)
    assert tuning.fit_step_response(t, np.full_like(t, 293.15), 10.0) is None
    assert tuning.fit_step_response(t, t.copy(), 0.0) is None


def test_rule_gains_by_hand():
    # K = 0.5 K/%, T = 120 s, L = 20 s: L/T = 1/6. Worked out by hand:
    # ITAE PID  Kp = 0.965/0.5 * 6^0.85 = 8.8509, Ti = 120/(0.796 - 0.1465/6) = 155.524,
    #           Td = 0.308 * 120 * 6^-0.929 = 6.9957
    # ITAE PI   Kp = 0.586/0.5 * 6^0.916 = 6.0494, Ti = 120/(1.03 - 0.165/6) = 119.701
    # SIMC PI   Kp = 120/(2 * 0.5 * 20) = 6, Ti = min(120, 160) = 120
    gains = tuning.rule_gains(tuning.FopdtModel(gain=-0.5, time_constant=120.0, dead_time=20.0))
    np.testing.assert_allclose(gains["itae-pid"], (8.8509, 155.524, 6.9957), rtol=1e-4)
    np.testing.assert_allclose(gains["itae-pi"], (6.0494, 119.701, 0.0), rtol=1e-4)
    np.testing.assert_allclose(gains["simc-pi"], (6.0, 120.0, 0.0), rtol=1e-12)


@pytest.fixture
def prepared(fopdt_config):
    planned = pipeline.plan(fopdt_config)
    cfg = load_config(planned["config"])
    return cfg, PreparedScenario(cfg, planned["scenarios"][1]["parameters"])


def test_the_step_test_of_the_bundled_plant_identifies_its_parameters(prepared):
    # the fixture's FMU is K = 0.5 K/%, T = 120 s, L = 20 s
    _, prep = prepared
    trajectory, du = prep.step_test()
    # 20 % of the range towards the setpoint, or as far as the limit allows (at least half)
    assert np.all(trajectory.u == trajectory.u[0])
    assert du == pytest.approx(trajectory.u[0] - prep.start.u) and 10.0 <= abs(du) <= 20.0
    fit, runs = pipeline.identify_plant(prep)
    model = fit.model
    assert fit.reliable and runs == 1
    assert model.gain == pytest.approx(0.5, rel=0.01)
    assert model.time_constant == pytest.approx(120.0, rel=0.02)
    assert model.dead_time == pytest.approx(20.0, abs=1.0)


def test_the_kick_edge_is_the_headroom_over_the_step(prepared):
    cfg, prep = prepared
    step = float(prep.r[0]) - prep.r_before
    headroom = 100.0 - prep.start.u if step > 0 else prep.start.u
    assert prep.kick_edge() == pytest.approx(headroom / abs(step), rel=1e-12)
    # one sample at Kp just above the edge saturates the first output; just below it does not
    edge = prep.kick_edge()
    limit = 100.0 if step > 0 else 0.0
    assert prep.simulate(cfg.reference_pid(edge * 1.001, 100.0, 0.0)).u[0] == limit
    assert prep.simulate(cfg.reference_pid(edge * 0.999, 100.0, 0.0)).u[0] != limit
    assert math.isfinite(edge)
