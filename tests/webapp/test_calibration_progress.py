"""The calibration page's progress bar: the engine's reports (screening, then fit) as a share
of the run that only grows, computed by hand for one stage of 4 tuners."""

from __future__ import annotations

from types import SimpleNamespace

from webapp.measured.calibrations import _Progress


def progress(*stages: tuple[str, int]) -> _Progress:
    setup = SimpleNamespace(
        classes=[SimpleNamespace(name=n, tuners=[f"p{j}" for j in range(k)]) for n, k in stages]
    )
    return _Progress(pk=0, setup=setup)


def test_screening_then_fit_of_one_stage():
    p = progress(("all", 4))  # fit: 8 rounds of 5 evaluations = 40; Morris r=10: 50 runs
    assert p.percent({"phase": "screening", "stage": "all", "done": 0, "total": 50}) == 0.0
    assert p.percent({"phase": "screening", "stage": "all", "done": 45, "total": 50}) == 50.0
    assert p.percent({"phase": "fit", "stage": "all", "evaluations": 4}) == round(5400 / 90, 1)
    assert p.percent({"phase": "fit", "stage": "all", "evaluations": 500}) == 95.0


def test_stages_take_equal_shares_and_the_bar_never_goes_back():
    p = progress(("flow", 2), ("air", 2))  # fit: 24 evaluations each, no screening
    reports = [{"phase": "fit", "stage": "flow", "evaluations": e} for e in range(0, 40, 3)]
    reports += [{"phase": "screening", "stage": "air", "done": d, "total": 6} for d in range(7)]
    reports += [{"phase": "fit", "stage": "air", "evaluations": e} for e in range(0, 40, 3)]
    shown = [p.percent(r) for r in reports]
    assert shown == sorted(shown)
    assert shown[0] == 0.0 and shown[-1] == 97.5
    assert p.percent({"phase": "fit", "stage": "air", "evaluations": 0}) == 50.0 + 50 * 6 / 30
