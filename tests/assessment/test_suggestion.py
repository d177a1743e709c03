"""The robust max-min choice, its penalty and the gain-scheduling hint on constructed cases
whose answer is known by hand or by brute force (no simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from assessment.advice import recommendation
from assessment.advice.checks import Constraints, excess, violations
from assessment.advice.robust import candidate_sets, clip, penalised, robust_choice
from assessment.advice.scheduling import scheduling_hint
from assessment.advice.suggestion import detuned

CONS = Constraints(
    max_overshoot=10.0,
    overshoot_floor=0.0,
    max_reversals_per_hour=20.0,
    reversal_deadband=1.0,
    check_oscillation=True,
    amplitude=0.2,
    count=4,
    min_half_period=10.0,
    min_gain_margin=None,
    min_phase_margin=None,
    max_ms=None,
)
BOUNDS = {"kp": (0.5, 10.0), "ti": (10.0, 1000.0), "td": (0.0, 0.0)}


def row(kpi, overshoot=0.0, reversals=0.0, oscillating=False, overshoot_abs=1.0):
    return {
        "kpi": kpi,
        "overshoot": overshoot,
        "overshoot_abs": overshoot_abs,
        "reversals_per_hour": reversals,
        "oscillating": oscillating,
        "oscillation_amplitude": 0.5 if oscillating else 0.0,
        "feasible": True,
        "failed": None,
    }


def constructed(x):
    """Two scenarios whose optima pull Kp apart (2 and 6) and agree on Ti = 100; scenario 0
    overshoots 5 % per unit of Kp above 1, so the 10 % limit caps Kp at 3."""
    kp, ti, _ = x
    shape = 20 * math.log(ti / 100.0) ** 2
    return {
        0: row(1 + (kp - 2) ** 2 + shape, overshoot=max(0.0, 5 * (kp - 1))),
        1: row(1 + (kp - 6) ** 2 + shape),
    }


def test_the_robust_choice_is_the_constrained_max_min():
    choice = robust_choice(
        lambda xs: [constructed(x) for x in xs],
        [(8.0, 500.0, 0.0), (1.0, 20.0, 0.0)],
        {0: 1.0, 1: 1.0},
        CONS,
        bounds=BOUNDS,
        evaluations=200,
    )
    # by hand: worst eta 1 / (1 + (kp - 6)^2) rises with Kp up to the cap Kp = 3, Ti = 100
    assert choice["feasible"]
    assert choice["x"][0] == pytest.approx(3.0, abs=0.02)
    assert choice["x"][1] == pytest.approx(100.0, rel=0.05)
    assert choice["worst_eta"] == pytest.approx(0.1, abs=2e-3)
    # and by brute force over a grid of the feasible sets
    grid = [(kp, 100.0, 0.0) for kp in np.linspace(0.5, 10.0, 951)]
    feasible = [x for x in grid if not violations(constructed(x)[0], CONS)]
    best = max(min(1 / constructed(x)[i]["kpi"] for i in (0, 1)) for x in feasible)
    assert choice["worst_eta"] == pytest.approx(best, abs=2e-3)


def flat_worst(x):
    """Scenario 0's KPI is 100 whatever the set (eta 0.01: a loop that never leaves its dead
    zone), scenario 1's as in ``constructed`` with an overshoot of 5 % per unit of Kp above 3."""
    kp, ti, _ = x
    shape = 20 * math.log(ti / 100.0) ** 2
    return {0: row(100.0), 1: row(1 + (kp - 6) ** 2 + shape, overshoot=max(0.0, 5 * (kp - 3)))}


def flat_choice(evaluations: int) -> dict:
    return robust_choice(
        lambda xs: [flat_worst(x) for x in xs],
        [(1.0, 500.0, 0.0), (8.0, 20.0, 0.0)],
        {0: 1.0, 1: 1.0},
        CONS,
        bounds=BOUNDS,
        evaluations=evaluations,
    )


def test_on_a_flat_worst_case_the_spread_climbs_to_the_constraint():
    choice = flat_choice(200)
    # by hand: every set with eta_1 >= 0.01 ties on the worst case (0.01, scenario 0); among
    # those the geometric mean sqrt(0.01 eta_1) is largest at the overshoot's cap Kp = 5,
    # Ti = 100, where eta_1 = 1 / (1 + 1) (the max-min alone keeps the first start)
    assert choice["max_min_eta"] == pytest.approx(0.01) and choice["worst_eta"] == 0.01
    assert choice["x"][0] == pytest.approx(5.0, abs=0.02)
    assert choice["x"][1] == pytest.approx(100.0, rel=0.05)
    assert choice["feasible"] and "the spread" in choice["source"]
    assert flat_choice(1)["x"] == (1.0, 500.0, 0.0)  # a budget of one set: no search moves


def test_without_the_constraint_the_max_min_sits_between_the_optima():
    loose = Constraints(**{**CONS.__dict__, "max_overshoot": None})
    choice = robust_choice(
        lambda xs: [constructed(x) for x in xs],
        [(8.0, 500.0, 0.0)],
        {0: 1.0, 1: 1.0},
        loose,
        bounds=BOUNDS,
        evaluations=200,
    )
    assert choice["x"][0] == pytest.approx(4.0, abs=0.02)  # 1 + (kp-2)^2 = 1 + (kp-6)^2
    assert choice["worst_eta"] == pytest.approx(0.2, abs=2e-3)


def test_any_set_that_meets_the_constraints_beats_any_that_does_not():
    kpi_opt = {0: 1.0}
    meets = {0: row(1000.0)}  # eta 0.001
    breaks = {0: row(1.0, overshoot=10.5)}  # eta 1, 0.5 % over the limit
    assert penalised(meets, kpi_opt, CONS) == pytest.approx(0.999)
    assert penalised(breaks, kpi_opt, CONS) == pytest.approx(1.05)
    assert penalised(meets, kpi_opt, CONS) < penalised(breaks, kpi_opt, CONS)


def test_each_broken_limit_is_named_and_weighed():
    r = row(5.0, overshoot=30.0, reversals=30.0, oscillating=True)
    reasons = violations(r, CONS)
    assert len(reasons) == 3
    assert "overshoot 30.0 %" in reasons[0] and "30.0 actuator reversals" in reasons[1]
    assert "oscillation" in reasons[2]
    assert excess(r, CONS) == pytest.approx(2.0 + 0.5 + 1.0)
    assert violations(row(5.0), CONS) == [] and excess(row(5.0), CONS) == 0.0


def test_an_overshoot_below_the_floor_passes_on_a_tiny_step():
    floored = Constraints(**{**CONS.__dict__, "overshoot_floor": 0.1})
    tiny = row(1.0, overshoot=50.0, overshoot_abs=0.05)  # 50 % of a 0.1 K step
    assert violations(tiny, floored) == [] and violations(tiny, CONS) != []


def test_a_failed_run_breaks_the_constraints():
    failed = {"kpi": math.inf, "failed": "the FMU stopped", "feasible": None}
    assert violations(failed, CONS) == ["the run failed: the FMU stopped"]
    assert excess(failed, CONS) == 1.0


def test_tightened_constraints_scale_the_limits():
    half = CONS.tightened(0.5)
    assert (half.max_overshoot, half.max_reversals_per_hour) == (5.0, 10.0)
    assert half.check_oscillation and half.amplitude == CONS.amplitude


def test_candidates_lie_inside_the_bounds_and_include_the_tested_controller():
    sets = candidate_sets(
        (20.0, 5.0, 3.0),
        [(2.0, 100.0, 0.0)],
        [{"gain": 0.5, "time_constant": 120.0, "dead_time": 20.0}],
        BOUNDS,
        tested=(1.0, None, 0.0),
        grid=3,
    )
    assert sets[0] == (10.0, 10.0, 0.0)  # the centre, clipped
    assert (1.0, 1000.0, 0.0) in sets  # no integral action: Ti at its upper bound
    assert len(sets) == len(set(sets)) and len(sets) >= 2 + 1 + 3 + 2 + 9 - 1
    for kp, ti, td in sets:
        assert 0.5 <= kp <= 10.0 and 10.0 <= ti <= 1000.0 and td == 0.0
    assert clip((0.1, 5000.0, 1.0), BOUNDS) == (0.5, 1000.0, 0.0)


def test_the_scheduling_hint_gives_regions_and_their_sets():
    # six scenarios over p in 0..5; set A is perfect where p < 3, set B where p >= 3, the
    # single set C is half as good everywhere
    params = {i: {"p": float(i)} for i in range(6)}
    kpi_opt = dict.fromkeys(range(6), 1.0)
    a, b, c = (1.0, 50.0, 0.0), (5.0, 50.0, 0.0), (3.0, 50.0, 0.0)
    evaluated = [
        (a, {i: row(1.0 if i < 3 else 10.0) for i in range(6)}),
        (b, {i: row(10.0 if i < 3 else 1.0) for i in range(6)}),
        (c, {i: row(2.0) for i in range(6)}),
    ]
    hint = scheduling_hint(evaluated, c, params, kpi_opt, CONS, min_gain=0.1)
    assert hint["worthwhile"] and hint["parameter"] == "p"
    assert hint["mean_eta_single"] == pytest.approx(0.5)
    assert hint["mean_eta_scheduled"] == pytest.approx(1.0)
    assert hint["gain"] == pytest.approx(1.0)
    low, high = hint["regions"]
    assert (low["kp"], high["kp"]) == (1.0, 5.0)
    assert low["scenarios"] == [0, 1, 2] and high["scenarios"] == [3, 4, 5]
    assert low["range"] == [0.0, 2.5] and high["range"] == [2.5, 5.0]


def test_no_scheduling_hint_when_one_set_serves_everywhere():
    params = {i: {"p": float(i)} for i in range(6)}
    kpi_opt = dict.fromkeys(range(6), 1.0)
    c = (3.0, 50.0, 0.0)
    evaluated = [
        (c, {i: row(1.02) for i in range(6)}),
        ((1.0, 50.0, 0.0), {i: row(1.0) for i in range(6)}),
    ]
    hint = scheduling_hint(evaluated, c, params, kpi_opt, CONS, min_gain=0.1)
    assert not hint["worthwhile"] and hint["gain"] == pytest.approx(0.02, abs=1e-9)


def report_of(*, met=True, n=50, n_pass=50, refinements=()):
    return {
        "constraints_met": met,
        "violations": [] if met else [{"index": 3, "reason": "overshoot 30.0 % above 10 %"}],
        "holdout": {"n": n, "n_pass": n_pass},
        "mean_improvement": 0.72,
        "refinements": list(refinements),
    }


def _verdict(report, feasible):
    return recommendation.decide(report, feasible=feasible, cons=CONS, margin=0.05)


def test_only_a_set_that_passes_everything_is_recommended():
    ok = _verdict(report_of(), True)
    assert (
        ok["recommended"] and ok["status"] == "recommended" and "all 50 holdout" in ok["statement"]
    )
    broken = _verdict(report_of(met=False), False)
    assert not broken["recommended"] and "scenario 3: overshoot 30.0 %" in broken["statement"]
    held = _verdict(report_of(n_pass=47), True)
    assert not held["recommended"] and held["status"] == "fails_holdout"
    assert "fails 3 of 50 holdout points" in held["statement"] and "72 %" in held["statement"]
    assert "cannot give both" not in held["statement"]


def test_a_dropped_refinement_says_the_plant_cannot_give_both():
    dropped = _verdict(report_of(n_pass=47, refinements=[{"kept": False}]), True)
    assert "cannot give both" in dropped["statement"]


def with_held_point(x):
    """``constructed`` and one operating point "h" that only constrains: it overshoots 4 % per
    unit of Kp above 1, so the 10 % limit there caps Kp at 3.5 (by hand)."""
    kp = x[0]
    return {**constructed(x), "h": row(50.0, overshoot=max(0.0, 4 * (kp - 1)))}


def refined_from(starts, evaluations):
    loose = Constraints(**{**CONS.__dict__, "max_overshoot": None})
    return robust_choice(
        lambda xs: [with_held_point(x) for x in xs],
        starts,
        {0: 1.0, 1: 1.0},
        loose,
        bounds=BOUNDS,
        evaluations=evaluations,
        holdout_cons=CONS,
    )


def test_a_refinement_holds_the_failed_point_and_keeps_the_performance_next_to_it():
    loose = Constraints(**{**CONS.__dict__, "max_overshoot": None})
    first = robust_choice(
        lambda xs: [constructed(x) for x in xs],
        [(8.0, 500.0, 0.0)],
        {0: 1.0, 1: 1.0},
        loose,
        bounds=BOUNDS,
        evaluations=200,
    )
    assert first["x"][0] == pytest.approx(4.0, abs=0.02)  # the max-min between the optima
    assert violations(with_held_point(first["x"])["h"], CONS)  # 12 % at the held point
    far = [(8.0, 500.0, 0.0), (1.0, 20.0, 0.0)]
    refined = refined_from([*detuned(first["x"], BOUNDS), *far], EVALS)
    # by hand: worst eta 1 / (1 + (kp - 6)^2) rises with Kp up to the held point's cap 3.5
    assert refined["feasible"] and not violations(with_held_point(refined["x"])["h"], CONS)
    assert refined["x"][0] == pytest.approx(3.5, abs=0.05)
    assert refined["worst_eta"] == pytest.approx(1 / (1 + 2.5**2), rel=0.03)
    # the same search from the far sets alone ends short of it within that budget
    assert refined_from(far, EVALS)["worst_eta"] < 0.9 * refined["worst_eta"]


EVALS = 25


def test_detuned_copies_are_slower_inside_the_bounds():
    x = (4.0, 100.0, 10.0)
    bounds = {"kp": (0.5, 10.0), "ti": (10.0, 200.0), "td": (0.0, 20.0)}
    sets = detuned(x, bounds)
    assert sets[0] == (3.8, 100.0, 10.0) and sets[1] == (3.8, pytest.approx(100 / 0.95), 10.0)
    assert all(s[0] < x[0] and s[1] >= x[1] and s[2] == x[2] for s in sets)
    assert all(10.0 <= s[1] <= 200.0 for s in sets) and max(s[1] for s in sets) == 200.0


def test_a_set_met_on_every_scenario_but_failing_holdout_points_names_them():
    # feasible False from the holdout alone: constraints met, no violation on the scenarios
    verdict = _verdict(report_of(n_pass=40), False)
    assert verdict["status"] == "fails_holdout" and "()" not in verdict["statement"]
    assert "fails 10 of 50 holdout points" in verdict["statement"]
    nothing = _verdict(report_of(), False)  # no reason known at all: no empty parentheses
    assert "()" not in nothing["statement"] and not nothing["recommended"]


def test_a_refinement_runs_its_points_only_for_the_starts_that_could_win():
    # The held point "h" only constrains: the starts' runs on the scenarios bound f from below,
    # so scoring them lazily on "h" gives the same choice with fewer runs there.
    held_runs = []

    def on_all(xs):
        held_runs.extend(xs)
        return [with_held_point(x) for x in xs]

    starts = [*detuned((4.0, 100.0, 0.0), BOUNDS), (8.0, 500.0, 0.0), (1.0, 20.0, 0.0)]
    starts += [(kp, ti, 0.0) for kp in (0.7, 1.5, 2.5, 6.0, 9.0) for ti in (30.0, 300.0)]
    loose = Constraints(**{**CONS.__dict__, "max_overshoot": None})

    def choice(**lazy):
        held_runs.clear()
        found = robust_choice(
            on_all, starts, {0: 1.0, 1: 1.0}, loose, bounds=BOUNDS, evaluations=EVALS,
            holdout_cons=CONS, **lazy,
        )  # fmt: skip
        return found, len(held_runs)

    full, n_full = choice()
    lazy, n_lazy = choice(scored=lambda xs: [constructed(x) for x in xs])
    assert lazy["x"] == full["x"] and lazy["source"] == full["source"]
    assert n_lazy <= n_full - len(starts) // 2
