"""The shared report sentences: rounding, signs and bounds, against values worked by hand."""

from __future__ import annotations

import pytest

from assessment.report import narrative
from assessment.report.plots import _log_ticks

CONFIG = {"simulation": {"reference": {"kp": [0.1, 50.0], "ti": [10.0, 2000.0], "td": [0, 100]}}}


@pytest.mark.parametrize(
    "fraction, text", [(-0.001, "0 %"), (0.004, "0 %"), (-0.12, "-12 %"), (0.985, "98 %")]
)
def test_percent_never_writes_minus_zero(fraction, text):
    assert narrative.percent(fraction) == text


@pytest.mark.parametrize(
    "fraction, words",
    [(0.85, "falls by 85 %"), (-0.05, "rises by 5 %"), (-0.001, "stays about the same")],
)
def test_change_words_give_the_direction(fraction, words):
    assert narrative.change_words(fraction) == words


def test_kp_at_the_upper_bound_is_on_it_and_td_0_is_not():
    hits = narrative.suggestion_on_bounds({"kp": 50.0, "ti": 30.0, "td": 0.0}, CONFIG)
    assert hits == [("kp", "upper", 50.0)]


def test_a_value_one_percent_of_the_log_range_inside_is_not_on_the_bound():
    # log(50 / 0.1) = 6.2146; 2 % of it below 50 is 50 * exp(-0.1243) = 44.16
    assert narrative.suggestion_on_bounds({"kp": 44.0, "ti": 300.0, "td": 10.0}, CONFIG) == []


def test_ti_at_the_lower_bound_is_named_in_the_caveat():
    text = narrative.bound_caveat({"kp": 1.0, "ti": 10.0, "td": 0.0}, CONFIG)
    assert "Ti 10.0 s is the lower bound" in text


def test_log_ticks_of_a_narrow_range_step_1_2_5_and_of_a_wide_one_by_decades():
    assert _log_ticks([1.2, 40.0])["tickvals"] == [1.0, 2.0, 5.0, 10.0, 20.0, 50.0][:6]
    wide = _log_ticks([0.01, 5000.0])["tickvals"]
    assert len(wide) <= 6 and all(b / a >= 10 for a, b in zip(wide, wide[1:], strict=False))


def test_a_suggestion_that_fails_its_checks_is_no_recommendation_in_any_sentence():
    suggestion = {
        "kp": 5.0,
        "ti": 100.0,
        "td": 0.0,
        "vendor": {"xp": 20.0, "tn": 100.0, "tv": 0.0},
        "recommended": False,
        "statement": "it oscillates at two holdout points.",
    }
    results = {
        "config": CONFIG,
        "scenarios": [{"index": 0, "status": "ok", "feasible": True, "parameters": {}}],
        "summary": {
            "eta": {"mean": 0.5, "min": 0.5, "max": 0.5},
            "suggestion": suggestion,
            "verification": {"mean_improvement": 0.3, "median_improvement": 0.3},
        },
    }
    text = narrative.report_text(results)
    assert text["change"].startswith(
        "Keep the controller as it is: we do not recommend a change. it oscillates"
    )
    assert "Set the controller to" not in text["change"]
    assert "the best setting found (not a recommendation)" in text["improvement"]
    assert text["next_steps"][0].startswith("Keep the tested controller; do not apply")
    assert not any(s.startswith("Apply the suggestion") for s in text["next_steps"])
