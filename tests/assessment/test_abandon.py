"""Early abandonment: a run stops once its running KPI passes the limit, and the searches that
use it visit the same points and find the same optimum as without it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from assessment import pipeline
from assessment.advice import kpi
from assessment.config.loading import load_config
from assessment.loop.scenario import PreparedScenario
from assessment.reference import search as reference
from assessment.reference import simplex


@pytest.fixture
def prep(fopdt_config):
    planned = pipeline.plan(fopdt_config)
    cfg = load_config(planned["config"])
    return PreparedScenario(cfg, planned["scenarios"][1]["parameters"])


@pytest.mark.parametrize("name", kpi.KPI_NAMES)
@pytest.mark.parametrize("native", [None, False])
def test_a_run_stops_at_the_first_sample_whose_running_kpi_passes_the_limit(
    prep, name, native, monkeypatch
):
    full = prep.simulate(prep.cfg.pid(), record=False)
    tau, e = full.t - prep.t_step, full.r - full.y
    total = kpi.integral_kpi(name, tau, e)
    limit = 0.4 * total
    # by hand: the running trapezoidal sums over the first samples; the first beyond the limit
    running = np.array([kpi.integral_kpi(name, tau[: k + 1], e[: k + 1]) for k in range(len(tau))])
    first = int(np.argmax(running > limit))
    stopped = _simulate(prep, name, limit, native, monkeypatch)
    value, done = stopped.abandoned
    assert done == first + 1
    assert value == pytest.approx(running[first], rel=1e-12) and value > limit
    np.testing.assert_array_equal(stopped.y[:done], full.y[:done])
    # the samples never simulated are unknown, not stale memory
    assert np.isnan(stopped.y[done:]).all() and np.isnan(stopped.u[done:]).all()


@pytest.mark.parametrize("native", [None, False])
def test_a_run_below_its_limit_is_the_run_without_one(prep, native, monkeypatch):
    full = prep.simulate(prep.cfg.pid(), record=False)
    total = kpi.integral_kpi("itae", full.t - prep.t_step, full.r - full.y)
    same = _simulate(prep, "itae", total * 1.001, native, monkeypatch)
    assert same.abandoned is None
    np.testing.assert_array_equal(same.y, full.y)
    np.testing.assert_array_equal(same.u, full.u)


def _simulate(prep, name, limit, native, monkeypatch):
    """prep's run of the tested PI with ``stop_above``; native False: in the Python loop."""
    from assessment.loop import cosim

    if native is False:
        monkeypatch.setattr(cosim, "_native_binding", lambda *a: None)
    return prep.simulate(prep.cfg.pid(), record=False, stop_above=(name, limit))


def test_index_value_gives_a_lower_bound_above_the_limit(prep):
    pid = prep.cfg.pid()
    exact = prep.index_value(pid)
    bound = prep.index_value(pid, limit=0.5 * exact)
    assert isinstance(bound, kpi.Partial)
    assert 0.5 * exact < bound <= exact and 0 < bound.fraction < 1
    assert prep.index_value(pid, limit=2 * exact) == exact


def rosenbrock(x):
    return (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2 + (x[2] - 0.3) ** 2


def test_the_simplex_takes_the_same_steps_when_it_gets_inf_above_each_limit():
    plain, bounded, abandoned = [], [], []

    def f(x):
        plain.append(tuple(x))
        return rosenbrock(x)

    def g(x, limit):
        bounded.append(tuple(x))
        v = rosenbrock(x)
        if v > limit:
            abandoned.append(tuple(x))
            return math.inf
        return v

    start = np.array([[0.2, 0.2, 0.9], [0.4, 0.2, 0.9], [0.2, 0.4, 0.9], [0.2, 0.2, 0.7]])
    opts = dict(lo=np.zeros(3), hi=np.ones(3), maxfev=400, xatol=1e-8, fatol=1e-10)
    a = simplex.minimize(f, start, **opts, adaptive=True)
    b = simplex.minimize(g, start, **opts, adaptive=True, bounded=True)
    assert bounded == plain
    assert len(abandoned) > 20  # the limit did spare runs
    assert np.array_equal(a.x, b.x) and a.fun == b.fun and a.nfev == b.nfev


@pytest.mark.parametrize("method", ["auto", "nelder-mead", "polish"])
def test_the_reference_search_visits_the_same_points_with_abandonment(prep, method):
    cfg = prep.cfg
    ref = cfg.simulation.reference
    bounds = {"kp": ref.kp, "ti": ref.ti, "td": ref.td}
    runs = {False: [], True: []}

    def objective(abandon):
        def f(kp, ti, td, limit=None):
            v = prep.index_value(cfg.reference_pid(kp, ti, td), limit=limit)
            runs[abandon].append(((kp, ti, td), v))
            return v

        return f

    found = {
        a: reference.optimize_reference(
            objective(a),
            bounds=bounds,
            method=method,
            max_evaluations=80,
            seed=3,
            hints=[(1.0, 400.0, 0.0)],
            kp_edge=prep.kick_edge(),
            abandon=a,
        )
        for a in (False, True)
    }
    first_visits = list(dict.fromkeys(x for x, _ in runs[True]))
    assert first_visits == [x for x, _ in runs[False]]
    assert found[True].x == found[False].x and found[True].fun == found[False].fun
    assert found[True].nfev == found[False].nfev
    # every run ended early or gave the exact value of the run without abandonment
    exact = dict(runs[False])
    for x, v in runs[True]:
        assert v == exact[x] or (isinstance(v, kpi.Partial) and v <= exact[x])
    assert found[True].windows < found[False].windows == found[False].runs


def test_a_budget_in_windows_buys_further_points_with_what_abandonment_saves(prep):
    cfg = prep.cfg
    ref = cfg.simulation.reference
    found = reference.optimize_reference(
        reference.scenario_objective(prep),
        bounds={"kp": ref.kp, "ti": ref.ti, "td": ref.td},
        max_evaluations=60,
        seed=3,
        kp_edge=prep.kick_edge(),
        abandon=True,
        budget_in_windows=True,
    )
    assert found.nfev > 60
    assert found.windows <= 60 + 1  # the run that crosses the budget completes


def test_with_the_budget_in_windows_the_search_begins_with_the_same_points(prep):
    cfg = prep.cfg
    ref = cfg.simulation.reference
    seen = {False: [], True: []}

    def objective(key):
        def f(kp, ti, td, limit=None):
            seen[key].append((kp, ti, td))
            return prep.index_value(cfg.reference_pid(kp, ti, td), limit=limit)

        return f

    found = {
        w: reference.optimize_reference(
            objective(w),
            bounds={"kp": ref.kp, "ti": ref.ti, "td": ref.td},
            max_evaluations=60,
            seed=3,
            kp_edge=prep.kick_edge(),
            abandon=w,
            budget_in_windows=w,
        )
        for w in (False, True)
    }
    first = list(dict.fromkeys(seen[True]))
    assert first[: len(seen[False])] == seen[False] and len(first) > len(seen[False])
    assert found[True].fun <= found[False].fun
