"""Verdicts that hold on FMUs with other tools' habits, built from our C (tests/fmus): numbered
log categories, a start that is not steady at the output's limit, a plant that does not
respond, a declared stop time shorter than the holdout's horizon; each with its verdict and
the exit code of ``run``."""

from __future__ import annotations

import copy
import json
import math

import pytest

from assessment.advice import holdout
from assessment.cli import EXIT_NONE_ASSESSED, EXIT_OK, eta_text, main
from assessment.config.loading import load_config
from assessment.fmi import fmu_description


def run(tmp_path, config, *extra):
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(config))
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--quiet", *extra])
    return code, out


def scenarios(out):
    return json.loads((out / "results.json").read_text())["scenarios"]


def loop(fmu, y, u, r0, r1, *, kp, ti, action="direct", n=2, **system) -> dict:
    return copy.deepcopy(
        {
            "name": "test loop",
            "system": {"fmu": str(fmu), "y": y, "u": u, **system},
            "controller": {"type": "pid", "kp": kp, "ti": ti, "action": action},
            "doe": {
                "n_scenarios": n,
                "seed": 3,
                "setpoint": {
                    "function": "step",
                    "initial": {"min": r0[0], "max": r0[1]},
                    "final": {"min": r1[0], "max": r1[1]},
                },
            },
            "simulation": {
                "time": 600.0,
                "initialization_time": 300.0,
                "step": 1.0,
                "reference": {"max_evaluations": 10},
            },
            # The suggestion is not what these tests are about: a small holdout, no search.
            "suggestion": {"holdout": {"n_points": 3}, "falsification": {"evaluations": 0}},
        }
    )


# --------------------------------------------------------------------------- the FMU's words


def test_numbered_log_categories_switch_on_their_lowest_levels(built_fmu):
    info = fmu_description.describe_model(built_fmu("levels"))
    assert fmu_description.debug_categories(info) == ["logLevel1", "logLevel2"]


def test_an_fmu_that_logs_under_numbered_categories_says_why_it_failed(tmp_path, built_fmu, capsys):
    config = loop(
        built_fmu("levels"), "level", "u", (1.0, 1.2), (1.3, 1.5), kp=20.0, ti=300.0,
        action="reverse", parameters={"h_max": 1.25},
    )  # fmt: skip
    code, out = run(tmp_path, config)
    assert code == EXIT_NONE_ASSESSED
    for s in scenarios(out):
        assert "the tank overflows: level" in s["error"]["message"]
    assert "the tank overflows" in capsys.readouterr().err


# --------------------------------------------------------------------------- unsteady starts


def tank_start(built_fmu, h_start: float) -> dict:
    """The tank started at h_start (not steady) with the valve limited to 30..100 %: held at
    30 % its level tends to q_in / (c 0.3) = 1.667 m with the rate c 0.3 / A = 0.0015 1/s."""
    config = loop(
        built_fmu("tank"), "level", "u", (2.6, 2.7), (2.8, 2.9), kp=20.0, ti=300.0,
        action="reverse", parameters={"steady_start": 0, "h_start": h_start},
    )  # fmt: skip
    config["controller"]["u_min"] = 30.0
    return config


def tank_level(h_start: float, t: float) -> float:
    h_ss = 0.005 / (0.01 * 0.3)
    return h_ss + (h_start - h_ss) * math.exp(-0.0015 * t)


def test_a_start_drifting_away_from_the_setpoint_at_the_output_limit_is_infeasible(
    tmp_path, built_fmu
):
    code, out = run(tmp_path, tank_start(built_fmu, 2.5))
    assert code == EXIT_NONE_ASSESSED
    for s in scenarios(out):
        assert s["status"] == "infeasible" and s["eta"] is None
        reason = s["infeasible_reason"]
        assert "cannot reach the setpoint" in reason and "away from it" in reason
        assert f"ends at {tank_level(2.5, 300.0):.6g}" in reason  # held at 30 % for 300 s
        assert "30 (u_min)" in reason


def test_a_start_still_moving_towards_an_unreached_setpoint_is_not_judged(tmp_path, built_fmu):
    code, out = run(tmp_path, tank_start(built_fmu, 1.2))
    assert code == EXIT_NONE_ASSESSED
    for s in scenarios(out):
        assert s["status"] == "infeasible" and s["eta"] is None
        assert s["infeasible_reason"].startswith("not judged: the plant is not steady")
        assert f"ends at {tank_level(1.2, 300.0):.6g}" in s["infeasible_reason"]


# --------------------------------------------------------------------------- no response


@pytest.mark.parametrize("action", ["direct", "reverse"])
def test_a_plant_whose_switch_is_off_does_not_respond_whatever_the_noise(
    tmp_path, built_fmu, action, capsys
):
    # The overwrite is not activated; u_ove leaks 1e-7 K/% into y: 1e-5 K over 0..100 %.
    config = loop(
        built_fmu("overwrite"), "y", "u_ove", (292, 294), (295, 297), kp=5.0, ti=200.0,
        action=action, parameters={"leak": 1e-7},
    )  # fmt: skip
    code, out = run(tmp_path, config)
    assert code == EXIT_NONE_ASSESSED
    for s in scenarios(out):
        assert s["status"] == "failed" and s["eta"] is None
        assert s["error"]["code"] == "plant_not_responding"
        assert "y does not respond to u (u_ove)" in s["error"]["message"]
        assert "1e-05 apart, less than 1 % of the setpoint's change" in s["error"]["message"]
    err = capsys.readouterr().err
    assert "wrong action" not in err
    assert err.count("set u_ove_activate true under system.inputs") == 1


# --------------------------------------------------------------------------- stop time


def stopping_loop(fmu) -> dict:
    return loop(fmu, "y", "u", (292, 294), (295, 297), kp=5.0, ti=200.0)


@pytest.mark.slow
def test_the_holdout_stays_within_a_stop_time_the_fmu_enforces(tmp_path, built_fmu):
    # The DOE runs to 600 s, the holdout's 3x horizon to 300 + 3 x 600 = 2100 s, past the
    # 1200 s the model runs to: cut back to 1200 s, each point runs and passes or fails.
    code, out = run(tmp_path, stopping_loop(built_fmu("stopping")))
    assert code == EXIT_OK
    summary = json.loads((out / "results.json").read_text())["summary"]
    said = "the holdout runs to 1200 s instead of 2100 s: stopping.fmu refuses to run past"
    assert any(said in w for w in summary["warnings"])
    held = summary["suggestion"]["holdout"]
    assert held["n"] == 3 and held["time"] == 900.0
    assert not any("past the stop time" in f["reason"] for f in held["failures"])


def test_a_declared_stop_time_the_fmu_runs_past_bounds_nothing(built_fmu):
    # tests/fmus/stages declares 3600 s and runs on past it
    config = loop(built_fmu("stages"), "y", "u", (292, 293), (294, 296), kp=10.0, ti=60.0)
    config["simulation"].update(time=1800.0, initialization_time=300.0)
    bound = holdout.holdout_horizon(load_config(config))
    assert bound.time == 300.0 + 3 * 1800.0 and bound.note is None


# --------------------------------------------------------------------------- quiet and exact


@pytest.mark.slow
def test_refused_derivative_evaluations_pass_and_are_summarised_not_printed(
    tmp_path, built_fmu, capfd
):
    # The medium model refuses derivatives more than 4 kPa from its last completed step:
    # CVode's long trial steps after the setpoint step fail, shorter ones pass.
    config = loop(
        built_fmu("medium"), "y", "u", (2.2, 2.4), (1.4, 1.6), kp=50.0, ti=60.0,
        action="reverse", fmi_type="me",
    )  # fmt: skip
    config["suggestion"] = {"holdout": {"n_points": 0}, "falsification": {"evaluations": 0}}
    code, out = run(tmp_path, config)
    assert code == EXIT_OK
    document = json.loads((out / "results.json").read_text())
    assert all(s["status"] == "ok" and s["eta"] is not None for s in document["scenarios"])
    assert any(
        "model exchange met trouble it got past" in w and "refused the derivatives" in w
        for w in document["summary"]["warnings"]
    )
    err = capfd.readouterr().err
    assert "[ERROR][rank" not in err and "cvHandleFailure" not in err  # SUNDIALS's own lines


def test_small_etas_keep_their_significant_digits():
    assert eta_text(1.3e-5) == "1.3e-05"
    assert eta_text(0.0049) == "0.0049"
    assert eta_text(0.5) == "0.500" and eta_text(0.0) == "0.000"
