"""The calibration page's progress bar: the engine's reports (screening, then every simulation
of the fit against its budget) as a share of the run that only grows and moves through the
whole fit, computed by hand for one stage of 4 tuners."""

from __future__ import annotations

from types import SimpleNamespace

from webapp.measured.calibrations import _Progress


def progress(*stages: tuple[str, int]) -> _Progress:
    setup = SimpleNamespace(
        classes=[SimpleNamespace(name=n, tuners=[f"p{j}" for j in range(k)]) for n, k in stages]
    )
    return _Progress(pk=0, setup=setup)


def fit(stage: str, evaluations: int, budget: int | None = 500) -> dict:
    return {"phase": "fit", "stage": stage, "evaluations": evaluations, "budget": budget}


def test_screening_then_fit_of_one_stage():
    p = progress(("all", 4))  # fit: 8 rounds of 5 simulations = 40 at first; Morris: 50
    assert p.percent({"phase": "screening", "stage": "all", "done": 0, "total": 50}) == 0.0
    assert p.percent({"phase": "screening", "stage": "all", "done": 45, "total": 50}) == 50.0
    assert p.percent(fit("all", 4)) == round(100 * 54 / 90, 1)
    # past the 8 rounds: one round (5) more than spent is still to come
    assert p.percent(fit("all", 100)) == round(100 * 150 / 155, 1)
    # at the budget it waits for the stage's end, short of 100 %
    assert p.percent(fit("all", 500)) == round(100 * 550 / 551, 1)


def test_the_bar_moves_with_every_simulation_of_a_long_fit():
    p = progress(("all", 4))
    shown = [p.percent(fit("all", e, None)) for e in range(0, 100, 5)]
    assert all(a < b for a, b in zip(shown, shown[1:], strict=False))
    assert shown[8] == round(100 * 40 / 45, 1) and shown[-1] < 100.0  # 40 of 45 after 8 rounds


def test_a_small_budget_is_the_end_of_the_fit():
    p = progress(("all", 4))
    assert p.percent(fit("all", 10, budget=20)) == 50.0  # 10 of the 20 it may take


def test_stages_take_equal_shares_and_the_bar_never_goes_back():
    p = progress(("flow", 2), ("air", 2))  # fit: 24 simulations at first, no screening
    reports = [fit("flow", e) for e in range(0, 40, 3)]
    reports += [{"phase": "screening", "stage": "air", "done": d, "total": 6} for d in range(7)]
    reports += [fit("air", e) for e in range(0, 40, 3)]
    shown = [p.percent(r) for r in reports]
    assert shown == sorted(shown)
    assert shown[0] == 0.0
    assert shown[-1] == round(50 + 50 * (6 + 39) / (6 + 42), 1)  # 39 spent, 3 to come
    assert p.percent(fit("air", 0)) == 50.0 + 50 * 6 / 30
