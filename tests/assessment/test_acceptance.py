"""Acceptance criteria on constructed responses at, just inside and just outside each threshold
(every expectation computed by hand from the construction), their scopes, the verdicts of
whole scenarios and the criteria in a config."""

from __future__ import annotations

import json

import numpy as np
import pytest

from assessment.acceptance import verdicts
from assessment.acceptance.criteria import CriteriaSet, Criterion
from assessment.acceptance.measures import Run
from assessment.cli import main
from assessment.config.loading import load_config
from assessment.errors import ConfigError
from assessment.measured import steps
from assessment.measured.trends import Series
from tests.assessment.configs import fopdt_config

WINDOW = 1800  # s, samples every 1 s: tau = 0, 1, ..., 1800
TAU = np.arange(WINDOW + 1, dtype=float)
R_BEFORE, R_FINAL = 0.0, 4.0  # a 4 K step: exact binary fractions keep the figures exact


def run(y, *, u=None, r_before=R_BEFORE, r_final=R_FINAL, u_before=50.0, eta=None) -> Run:
    return Run(
        tau=TAU,
        r=np.full(TAU.size, r_final),
        y=np.asarray(y, dtype=float),
        u=np.full(TAU.size, 50.0) if u is None else np.asarray(u, dtype=float),
        r_before=r_before,
        u_before=u_before,
        eta=eta,
    )


def criterion(kpi, threshold, unit, **settings) -> Criterion:
    scope = settings.pop("scope", "all")
    return Criterion(id=kpi, kpi=kpi, threshold=threshold, unit=unit, scope=scope, **settings)


def outcome(c: Criterion, r: Run) -> tuple[str, float | None]:
    v = verdicts.judge(c, r)
    return v["status"], v["margin"]


# --------------------------------------------------------------------------- settling time


def held_off(seconds: int, offset: float = 0.5) -> np.ndarray:
    """y off the final setpoint by ``offset`` until ``seconds`` after the step, then on it: the
    last sample outside a band of 0.3 is at seconds - 1, so the settling time is ``seconds``."""
    return np.where(TAU < seconds, R_FINAL + offset, R_FINAL)


@pytest.mark.parametrize(
    "seconds, status, margin_min",
    [(599, "pass", 1 / 60), (600, "pass", 0.0), (601, "fail", -1 / 60)],
)
def test_settling_time_at_inside_and_outside_ten_minutes(seconds, status, margin_min):
    # band: max(5 % of 4 K, 0.3 K) = 0.3 K; 0.5 K off is outside, on the setpoint inside
    c = criterion("settling_time", 10.0, "min", band=0.05, band_abs=0.3, scope="setpoint_steps")
    got, margin = outcome(c, run(held_off(seconds)))
    assert got == status
    assert margin == pytest.approx(margin_min, abs=1e-12)


def test_settling_band_is_the_wider_of_its_share_and_its_least_width():
    # 0.25 K off: outside a band of 0.2 K (5 % of 4 K), inside one of at least 0.3 K
    y = held_off(900, offset=0.25)
    narrow = criterion("settling_time", 600.0, "s", band=0.05, band_abs=0.0)
    wide = criterion("settling_time", 600.0, "s", band=0.05, band_abs=0.3)
    assert verdicts.judge(narrow, run(y))["value"] == 900.0
    assert verdicts.judge(wide, run(y))["value"] == 0.0


def test_settling_in_percent_of_the_window_and_never_settling():
    c = criterion("settling_time", 50.0, "%", band=0.05, band_abs=0.3)
    assert outcome(c, run(held_off(900))) == ("pass", 0.0)  # 900 s of 1800 s
    assert outcome(c, run(held_off(901)))[0] == "fail"
    never = verdicts.judge(c, run(held_off(WINDOW + 1)))  # off to the last sample
    assert never["status"] == "fail" and never["value"] is None
    assert "not in the band of 0.3 at the end of the window" in never["reason"]


# --------------------------------------------------------------------------- rise time


def two_stage(first: int, second: int) -> np.ndarray:
    """y at 0 until ``first``, half the step until ``second``, then the whole step: 10 % is
    reached at ``first``, 90 % at ``second``, so the rise time is second - first."""
    return np.select([TAU < first, TAU < second], [R_BEFORE, R_FINAL / 2], R_FINAL)


@pytest.mark.parametrize(
    "rise, status, margin", [(299, "pass", 1.0), (300, "pass", 0.0), (301, "fail", -1.0)]
)
def test_rise_time_at_inside_and_outside_five_minutes(rise, status, margin):
    c = criterion("rise_time", 300.0, "s", scope="setpoint_steps")
    assert outcome(c, run(two_stage(100, 100 + rise))) == (status, margin)


def test_a_response_that_never_reaches_ninety_percent_fails_the_rise_time():
    c = criterion("rise_time", 300.0, "s")
    v = verdicts.judge(c, run(np.full(TAU.size, R_FINAL / 2)))
    assert v["status"] == "fail" and "90 %" in v["reason"]


# --------------------------------------------------------------------------- overshoot


def peaking(peak: float) -> np.ndarray:
    """y at the final setpoint except one sample at ``peak`` (K above the start)."""
    y = np.full(TAU.size, R_FINAL)
    y[200] = peak
    return y


@pytest.mark.parametrize(
    "peak, status, margin",
    [(4.396, "pass", 0.1), (4.4, "pass", 0.0), (4.404, "fail", -0.1)],
)
def test_overshoot_at_inside_and_outside_ten_percent(peak, status, margin):
    # (peak - 4) / 4: 9.9 %, 10 %, 10.1 % of the step
    c = criterion("overshoot", 10.0, "%", scope="setpoint_steps")
    got, m = outcome(c, run(peaking(peak)))
    assert got == status and m == pytest.approx(margin, abs=1e-9)


def test_overshoot_in_the_unit_of_y():
    c = criterion("overshoot", 0.4, "y")
    assert outcome(c, run(peaking(4.39)))[0] == "pass"
    assert outcome(c, run(peaking(4.4)))[0] == "pass"
    got, m = outcome(c, run(peaking(4.41)))
    assert got == "fail" and m == pytest.approx(-0.01)


# --------------------------------------------------------------------------- steady state


@pytest.mark.parametrize(
    "below, status, margin", [(0.49, "pass", 0.01), (0.5, "pass", 0.0), (0.51, "fail", -0.01)]
)
def test_steady_state_error_at_inside_and_outside_half_a_kelvin(below, status, margin):
    # y below the setpoint by ``below`` over the second half: the mean error of the last 5 %
    y = np.where(TAU < 900, R_FINAL, R_FINAL - below)
    got, m = outcome(criterion("steady_state_error", 0.5, "y"), run(y))
    assert got == status and m == pytest.approx(margin, abs=1e-12)


def test_steady_state_error_counts_either_sign_and_in_percent_of_the_step():
    above = np.full(TAU.size, R_FINAL + 0.5)  # 0.5 K above: 12.5 % of the 4 K step
    assert outcome(criterion("steady_state_error", 0.5, "y"), run(above)) == ("pass", 0.0)
    assert outcome(criterion("steady_state_error", 12.5, "%"), run(above)) == ("pass", 0.0)
    assert outcome(criterion("steady_state_error", 12.4, "%"), run(above))[0] == "fail"


# --------------------------------------------------------------------------- oscillation


@pytest.mark.parametrize("amplitude, status", [(0.19, "pass"), (0.2, "pass"), (0.21, "fail")])
def test_oscillation_at_inside_and_outside_its_amplitude(amplitude, status):
    # e = A sin(2 pi tau / 200 s) at a constant setpoint: half-cycles of 100 s, each a load
    # exactly when A exceeds the amplitude (the trapezoids of a sampled sine come out a hair
    # smaller than its integral, so at the amplitude it is no load)
    y = R_FINAL - amplitude * np.sin(2 * np.pi * TAU / 200.0)
    c = criterion("oscillation", 0.2, "y", count=4, min_half_period=10.0)
    v = verdicts.judge(c, run(y, r_before=R_FINAL))
    assert v["status"] == status
    assert v["value"] == pytest.approx(amplitude, rel=1e-3)  # the largest half-cycle's


def test_a_decaying_oscillation_is_not_sustained():
    y = R_FINAL - 0.5 * np.exp(-TAU / 200.0) * np.sin(2 * np.pi * TAU / 200.0)
    c = criterion("oscillation", 0.2, "y", count=4, min_half_period=10.0)
    assert verdicts.judge(c, run(y, r_before=R_FINAL))["status"] == "pass"


# --------------------------------------------------------------------------- reversals


def zigzag(turns: int) -> np.ndarray:
    """u from 40 % up and down between 40 and 50 % (a turn every 50 s) for ``turns`` turns,
    then 5 % back from the last one and held: each turn is a reversal of more than 1 %."""
    u = np.full(TAU.size, 40.0)
    for k in range(TAU.size):
        leg, into = divmod(k, 50)
        if leg < turns:
            u[k] = 40.0 + (into if leg % 2 == 0 else 50 - into) / 5.0
        else:
            rising = turns % 2 == 0
            edge = 40.0 if rising else 50.0
            u[k] = edge + (1 if rising else -1) * min(k - 50 * turns, 25) / 5.0
    return u


@pytest.mark.parametrize(
    "turns, status, margin", [(9, "pass", 2.0), (10, "pass", 0.0), (11, "fail", -2.0)]
)
def test_reversals_per_hour_at_inside_and_outside_twenty(turns, status, margin):
    # the window is half an hour: 9, 10, 11 turns are 18, 20, 22 per hour
    c = criterion("reversals_per_hour", 20.0, "1/h", deadband=1.0)
    got, m = outcome(c, run(np.full(TAU.size, R_FINAL), u=zigzag(turns), u_before=40.0))
    assert got == status and m == pytest.approx(margin)


def test_turns_within_the_deadband_are_no_reversals():
    u = 50.0 + 0.4 * np.sign(np.sin(2 * np.pi * TAU / 20.0))  # 0.8 % turns, deadband 1 %
    c = criterion("reversals_per_hour", 0.0, "1/h", deadband=1.0)
    assert outcome(c, run(np.full(TAU.size, R_FINAL), u=u)) == ("pass", 0.0)


# --------------------------------------------------------------------------- saturation


@pytest.mark.parametrize(
    "seconds, status, margin",
    [(449, "pass", 100 / 1800), (450, "pass", 0.0), (451, "fail", -100 / 1800)],
)
def test_time_at_a_limit_at_inside_and_outside_a_quarter_of_the_window(seconds, status, margin):
    # u at 100 % for the first ``seconds`` samples: each holds for its 1 s interval
    u = np.where(TAU < seconds, 100.0, 60.0)
    got, m = outcome(criterion("saturation_time", 25.0, "%"), run(np.full(TAU.size, 4.0), u=u))
    assert got == status and m == pytest.approx(margin, abs=1e-12)


def test_time_at_a_limit_in_minutes():
    u = np.where(TAU < 450, 0.0, 60.0)
    assert outcome(criterion("saturation_time", 7.5, "min"), run(held_off(0), u=u))[0] == "pass"
    assert outcome(criterion("saturation_time", 7.49, "min"), run(held_off(0), u=u))[0] == "fail"


# --------------------------------------------------------------------------- eta


@pytest.mark.parametrize("eta, status", [(0.51, "pass"), (0.5, "pass"), (0.49, "fail")])
def test_eta_at_least(eta, status):
    got, m = outcome(criterion("eta", 0.5, "1"), run(held_off(0), eta=eta))
    assert got == status and m == pytest.approx(eta - 0.5)


def test_eta_of_a_run_without_a_reference_is_not_applicable():
    v = verdicts.judge(criterion("eta", 0.5, "1"), run(held_off(0)))
    assert v["status"] == "not_applicable" and "reference" in v["reason"]


# --------------------------------------------------------------------------- scopes, scenarios


def test_a_disturbance_step_is_out_of_a_setpoint_scope_and_has_no_overshoot():
    constant = run(np.full(TAU.size, R_FINAL), r_before=R_FINAL)
    scoped = criterion("settling_time", 10.0, "min", band=0.05, scope="setpoint_steps")
    assert verdicts.judge(scoped, constant)["reason"] == "not a setpoint step"
    unscoped = criterion("overshoot", 10.0, "%", scope="all")
    assert verdicts.judge(unscoped, constant)["status"] == "not_applicable"
    only = criterion("steady_state_error", 0.5, "y", scope="disturbance_steps")
    assert verdicts.judge(only, run(held_off(0)))["reason"] == "not a disturbance step"
    # a disturbance step settles in band_abs alone
    bumped = run(held_off(300), r_before=R_FINAL)
    band = criterion("settling_time", 10.0, "min", band=0.05, band_abs=0.3)
    assert verdicts.judge(band, bumped)["value"] == 5.0
    no_band = criterion("settling_time", 10.0, "min", band=0.05, band_abs=0.0)
    assert verdicts.judge(no_band, bumped)["status"] == "not_applicable"


def _scenario(index, y, **extra) -> dict:
    trajectory = {"t": (TAU + 300.0).tolist(), "y": list(y), "r": [R_FINAL] * TAU.size}
    trajectory["u"] = [50.0] * TAU.size
    return {
        "index": index,
        "status": "ok",
        "feasible": True,
        "eta": 0.4,
        "start": {"r": R_BEFORE, "u": 50.0},
        "tested": {"trajectory": trajectory},
        **extra,
    }


def test_verdicts_of_scenarios_with_a_suggestion_and_the_statement():
    acceptance = {
        "name": "test",
        "template": "generic",
        "criteria": [
            criterion("settling_time", 10.0, "min", band=0.05, band_abs=0.3).to_dict(),
            criterion("overshoot", 10.0, "%", scope="setpoint_steps").to_dict(),
        ],
    }
    config = {"simulation": {"step": 1.0, "initialization_time": 300.0}, "controller": {}}
    fast = {"trajectory": _scenario(0, held_off(300, -0.5))["tested"]["trajectory"]}
    results = [
        _scenario(
            0, held_off(900, -0.5), suggested=fast
        ),  # slow (below the setpoint, no overshoot); the suggestion settles in 5 min
        _scenario(1, peaking(4.8), suggested=fast),  # 20 % overshoot
        _scenario(2, held_off(60, -0.5), suggested=fast),
        {"index": 3, "status": "failed", "error": {"code": "x", "message": "crashed"}},
        {**_scenario(4, held_off(60, -0.5)), "feasible": False, "infeasible_reason": "too cold"},
    ]
    part = verdicts.assess(acceptance, config, results, y_unit="K")
    tested = part["tested"]
    assert [s["status"] for s in tested["scenarios"]] == [
        "fail",
        "fail",
        "pass",
        "not_applicable",
        "not_applicable",
    ]
    assert tested["by_criterion"]["settling_time"]["failed"] == [0]
    assert tested["by_criterion"]["overshoot"]["failed"] == [1]
    v = tested["scenarios"][0]["verdicts"]["settling_time"]
    assert v["value"] == 15.0 and v["margin"] == -5.0
    assert (
        tested["scenarios"][3]["verdicts"]["overshoot"]["reason"] == "the scenario failed: crashed"
    )
    assert tested["scenarios"][4]["verdicts"]["overshoot"]["reason"] == "infeasible: too cold"
    assert part["suggested"]["n_pass"] == 3
    assert part["statement"] == (
        "The tested controller passes every criterion on 1 of 3 scenarios (2 not applicable: "
        "failed or infeasible); with the suggested setting, 3 of 3 would pass."
    )
    assert part["criteria"][0]["label"] == (
        "settling time <= 10 min (band 5 % of the step, at least 0.3 K)"
    )
    lines = verdicts.lines(part)
    assert "tested 2 pass, 1 fail (0), 2 n/a; suggested 3 pass, 0 fail, 2 n/a" in lines[1]


# --------------------------------------------------------------------------- in a config


def _pump(acceptance) -> dict:
    return {
        "system": {"type": "reheater-pump-loop"},
        "controller": {"type": "pid", "kp": 1.2, "ti": 130.0},
        "doe": {"n_scenarios": 2},
        "acceptance": acceptance,
    }


def test_a_config_takes_its_system_types_template_and_keeps_it_complete():
    cfg = load_config(_pump({}), check_model=False)
    acceptance = cfg.to_dict()["acceptance"]
    assert acceptance["template"] == "reheater-pump-loop"
    ids = [c["id"] for c in acceptance["criteria"]]
    assert ids == [
        "settling",
        "overshoot",
        "steady_state",
        "oscillation",
        "reversals",
        "saturation",
    ]
    settling = CriteriaSet.of(acceptance).criteria[0]
    assert (settling.threshold, settling.unit, settling.band, settling.band_abs) == (
        30.0,
        "min",
        0.05,
        0.3,
    )
    assert settling.scope == "setpoint_steps" and settling.note


def test_a_config_without_acceptance_judges_nothing():
    raw = _pump({})
    del raw["acceptance"]
    assert "acceptance" not in load_config(raw, check_model=False).to_dict()


def test_edited_criteria_get_their_defaults_from_the_config():
    cfg = load_config(
        _pump(
            {
                "name": "Tender spec",
                "criteria": [
                    {"kpi": "settling_time", "threshold": 20, "unit": "min"},
                    {"kpi": "reversals_per_hour", "threshold": 10},
                    {"kpi": "reversals_per_hour", "threshold": 5, "scope": "disturbance_steps"},
                ],
            }
        ),
        check_model=False,
    )
    c = cfg.to_dict()["acceptance"]
    assert c["name"] == "Tender spec"
    assert c["criteria"][0] == {
        "id": "settling_time",
        "kpi": "settling_time",
        "threshold": 20.0,
        "unit": "min",
        "scope": "setpoint_steps",
        "note": "",
        "band": 0.05,
        "band_abs": 0.0,
    }
    assert [x["id"] for x in c["criteria"][1:]] == ["reversals_per_hour", "reversals_per_hour_2"]
    assert c["criteria"][1]["deadband"] == 1.0 and c["criteria"][1]["unit"] == "1/h"


@pytest.mark.parametrize(
    "acceptance, pointer, words",
    [
        ({"template": "boiler"}, "/acceptance/template", "unknown template 'boiler'"),
        (
            {"criteria": [{"kpi": "overshoot", "threshold": 1, "unit": "min"}]},
            "/acceptance/criteria/0/unit",
            "overshoot is judged in %, y",
        ),
        ({"criteria": [{"kpi": "overshoot"}]}, "/acceptance/criteria/0/threshold", "required"),
        (
            {
                "criteria": [
                    {"kpi": "eta", "threshold": 0.5, "id": "a"},
                    {"kpi": "eta", "id": "a", "threshold": 1},
                ]
            },
            "/acceptance/criteria/1/id",
            "given to two criteria",
        ),
        ({"criteria": [{"kpi": "speed", "threshold": 1}]}, "/acceptance/criteria/0/kpi", ""),
        (
            {"criteria": [{"kpi": "oscillation", "threshold": 0}]},
            "/acceptance/criteria/0/threshold",
            "> 0",
        ),
    ],
)
def test_bad_criteria_are_refused_at_their_pointer(acceptance, pointer, words):
    with pytest.raises(ConfigError) as err:
        load_config(_pump(acceptance), check_model=False)
    found = [i for i in err.value.issues if i.pointer == pointer]
    assert found, err.value.issues
    assert words in found[0].message


# --------------------------------------------------------------------------- measured steps


def test_measured_steps_are_judged_by_the_same_criteria():
    # a trend at 10 s: the setpoint steps 20 -> 22 degC at 600 s, y follows it 300 s later;
    # a second step 22 -> 24 degC at 4200 s has a gap in its window
    t = np.arange(0.0, 7200.0, 10.0)
    r = np.where(t < 600, 20.0, np.where(t < 4200, 22.0, 24.0))
    y = np.where(t < 900, 20.0, np.where(t < 4200, 22.0, 23.0))
    u = np.full(t.size, 40.0)
    valid = np.ones(t.size, dtype=bool)
    valid[500:510] = False  # 5000-5090 s
    series = Series(
        t=t + 1.8e9,
        values={"r": r, "y": y, "u": u},
        valid=valid,
        step=10.0,
        units={"r": "degC", "y": "degC", "u": "%"},
    )
    found = steps.step_runs(series, r="r", y="y", u="u", window=1800.0)
    assert [s["r_after"] for s in found] == [22.0, 24.0]
    assert found[1]["run"] is None and "gap" in found[1]["reason"]
    acceptance = {
        "criteria": [criterion("settling_time", 5.0, "min", band=0.05, band_abs=0.3).to_dict()]
    }
    judged = verdicts.judge_steps(acceptance, found, y_unit="K")
    first = judged["steps"][0]["verdicts"]["settling_time"]
    assert (first["status"], first["value"]) == ("pass", 5.0)  # in the band from 300 s on
    assert judged["steps"][1]["status"] == "not_applicable"
    assert judged["statement"] == "On the plant, 1 of 1 measured step pass every criterion."


# --------------------------------------------------------------------------- the command line


def test_run_with_criteria_prints_the_verdicts_and_keeps_them_in_results_json(tmp_path, capsys):
    config = fopdt_config(2, evaluations=30)
    config["suggestion"] = {"holdout": {"n_points": 0}, "falsification": {"evaluations": 0}}
    # the tested Kp 1 %/K, Ti 100 s settles in 6 min of the 10 min window, its eta is 0.016
    config["acceptance"] = {
        "criteria": [
            {"kpi": "settling_time", "threshold": 5, "unit": "min", "band": 0.02},
            {"kpi": "eta", "threshold": 0.5},
        ]
    }
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(config))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert (
        "acceptance (Generic loop): The tested controller passes every criterion on 0 of 2" in out
    )
    assert (
        "settling time <= 5 min (band 2 % of the step), setpoint steps: tested 0 pass, 2 fail"
        in out
    )
    kept = json.loads((tmp_path / "out" / "results.json").read_text())
    part = kept["summary"]["acceptance"]
    assert kept["config"]["acceptance"]["criteria"][1]["unit"] == "1"
    settling = part["tested"]["scenarios"][0]["verdicts"]["settling_time"]
    assert settling["status"] == "fail" and settling["margin"] < 0
    assert part["suggested"]["by_criterion"]["eta"]["n_pass"] == 2
