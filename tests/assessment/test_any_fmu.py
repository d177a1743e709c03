"""FMUs with the properties of other tools' exports, built from our C (tests/fmus): what
``validate`` accepts runs, each failure names its cause once, and ``run`` exits accordingly."""

from __future__ import annotations

import json
import math
import re
import subprocess

import numpy as np
import pytest

from assessment import pipeline
from assessment.cli import EXIT_NONE_ASSESSED, main
from assessment.config import requirements
from assessment.errors import FmuError
from assessment.fmi import fmu, fmu_description
from assessment.loop import cosim
from tests.assessment.test_fmu import rewrite
from tests.fmus import build_test_fmu


def write(tmp_path, config, name="cfg.json"):
    path = tmp_path / name
    path.write_text(json.dumps(config))
    return path


def run(tmp_path, config):
    out = tmp_path / "out"
    return main(["run", str(write(tmp_path, config)), "--out", str(out), "--quiet"]), out


def test_every_scenario_failing_exits_3_with_the_cause_once_and_the_results(
    tmp_path, tank_config, capsys
):
    tank_config["system"]["parameters"] = {"h_max": 1.25}  # every run overflows the tank
    code, out = run(tmp_path, tank_config)
    assert code == EXIT_NONE_ASSESSED == 3
    err = capsys.readouterr().err
    assert err.count("the tank overflows") == 1
    assert "every scenario failed" in err
    document = json.loads((out / "results.json").read_text())
    assert [s["status"] for s in document["scenarios"]] == ["failed"] * 3
    assert (out / "report.html").is_file() and (out / "scenarios.csv").is_file()


def test_the_exit_codes_are_in_the_help(capsys):
    try:
        main(["--help"])
    except SystemExit:
        pass
    text = " ".join(capsys.readouterr().out.split())
    assert "exit codes:" in text and "3 run: no scenario could be assessed" in text


# --------------------------------------------------------------------------- validate == run


def validate(tmp_path, config, capsys):
    code = main(["validate", str(write(tmp_path, config))])
    return code, capsys.readouterr().err


def test_validate_loads_the_binary_and_names_a_missing_library(
    tmp_path, tank_fmu, tank_config, capsys
):
    (tmp_path / "gone.c").write_text("int gone(void) { return 1; }\n")
    (tmp_path / "model.c").write_text("int gone(void);\nint use(void) { return gone(); }\n")
    gcc = ["gcc", "-shared", "-fPIC", "-o"]
    subprocess.run([*gcc, "libloopcheckgone.so", "gone.c"], cwd=tmp_path, check=True)
    subprocess.run([*gcc, "m.so", "model.c", "-L.", "-lloopcheckgone"], cwd=tmp_path, check=True)
    (tmp_path / "libloopcheckgone.so").unlink()
    so = (tmp_path / "m.so").read_bytes()
    path = rewrite(tank_fmu, tmp_path / "deps.fmu", replace={"binaries/linux64/tank.so": so})
    tank_config["system"]["fmu"] = str(path)
    code, err = validate(tmp_path, tank_config, capsys)
    assert code == 2
    assert "/system/fmu" in err and "libloopcheckgone.so" in err


def test_validate_refuses_an_interface_the_fmu_lacks(tmp_path, tank_fmu, tank_config, capsys):
    md = lambda s: re.sub(r"<CoSimulation[^>]*/>", "", s)  # noqa: E731
    tank_config["system"]["fmu"] = str(rewrite(tank_fmu, tmp_path / "me.fmu", md=md))
    tank_config["system"]["fmi_type"] = "cs"
    code, err = validate(tmp_path, tank_config, capsys)
    assert code == 2
    assert "/system/fmi_type: me.fmu does not support co-simulation; set system.fmi_type" in err


def test_validate_refuses_an_fmu_without_a_binary_for_this_platform(
    tmp_path, tank_fmu, tank_config, capsys
):
    moved = {"binaries/linux64/tank.so": "binaries/win64/tank.dll"}
    tank_config["system"]["fmu"] = str(rewrite(tank_fmu, tmp_path / "win.fmu", rename=moved))
    code, err = validate(tmp_path, tank_config, capsys)
    assert code == 2 and "/system/fmu: win.fmu has no binary for this platform" in err


def test_validate_initialises_the_fmu_with_its_parameters(tmp_path, tank_config, capsys):
    tank_config["system"]["parameters"] = {"A": -1.0}
    code, err = validate(tmp_path, tank_config, capsys)
    assert code == 2 and "the cross-section A = -1 m2 must be positive" in err


def test_validate_and_run_apply_one_rule_to_u(tmp_path, tank_fmu, tank_config, capsys):
    tank_config["system"]["u"] = "A"  # a fixed parameter: it cannot change between steps
    code, err = validate(tmp_path, tank_config, capsys)
    expected = (
        "'A' is a fixed parameter of type Real in tank.fmu, not a numeric (float or integer) "
        "input, or a tunable numeric parameter; candidates: u, q_in"
    )
    assert code == 2 and f"/system/u: {expected}" in err
    with pytest.raises(FmuError) as e:
        fmu.open_system(tank_fmu).check_variables({"/system/y": "level", "/system/u": "A"})
    assert e.value.issues[0].message == expected and e.value.code == "fmu_variable_not_input"


# --------------------------------------------------------------------------- the loop's action


def test_a_controller_acting_against_the_plant_gets_a_verdict_not_an_eta(
    tmp_path, tank_config, capsys
):
    tank_config["controller"]["action"] = "direct"  # the level falls as the valve opens
    code, out = run(tmp_path, tank_config)
    assert code == EXIT_NONE_ASSESSED
    err = capsys.readouterr().err
    assert err.count("wrong action: level falls with u") == 1
    assert "set controller.action to 'reverse'" in err
    document = json.loads((out / "results.json").read_text())
    codes = {s["error"]["code"] for s in document["scenarios"]}
    assert codes == {"action_mismatch"}
    summary = document["summary"]
    assert summary["suggestion"] is None and summary["eta"]["mean"] is None
    assert any("wrong action" in w for w in summary["warnings"])


@pytest.mark.slow
def test_action_auto_takes_the_plants_sense(tmp_path, tank_config, capsys):
    planned = pipeline.plan(tank_config)
    stated = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    tank_config["controller"]["action"] = "auto"
    planned = pipeline.plan(tank_config)
    auto = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    assert auto["start"]["action"] == "reverse"
    assert auto["tested"]["kpis"] == stated["tested"]["kpis"]
    assert auto["eta"] == stated["eta"]
    summary = pipeline.summarize(planned["config"], [auto])
    assert any("'auto'" in w and "'reverse'" in w for w in summary["warnings"])


# --------------------------------------------------------------------------- steady start


def ramping(tank_config, final):
    """The tank still filling from 0.3 m when the step comes (it starts far from steady)."""
    tank_config["system"]["parameters"] = {"steady_start": 0, "h_start": 0.3}
    tank_config["doe"]["setpoint"]["final"] = final
    return tank_config


@pytest.mark.slow
def test_a_plant_still_moving_at_the_step_is_warned_with_figures_and_remedy(
    tmp_path, tank_config, capsys
):
    code, out = run(tmp_path, ramping(tank_config, {"min": 1.3, "max": 1.5}))
    assert code == 0
    err = capsys.readouterr().err
    assert err.count("not steady at the step") == 1  # once for the run
    assert "3 of 3 scenarios start from a plant that is not steady" in err
    document = json.loads((out / "results.json").read_text())
    first = document["scenarios"][0]
    assert first["start"]["steady"] is False and first["start"]["drift"] > 0
    note = next(w for w in first["warnings"] if "not steady" in w)
    assert f"change {first['start']['drift']:+.4g}" in note
    assert "longer simulation.initialization_time" in note and "fmi_type 'me'" in note


def test_a_start_still_rising_below_an_unreached_setpoint_is_not_counted(tmp_path, tank_config):
    # 2.2 m lies above every level the still-filling tank reaches by the step (1.8 m at a
    # closed valve); it still rises, but whether it gets there the runs do not show: the
    # scenario is not judged, and never counted with an eta.
    planned = pipeline.plan(ramping(tank_config, 2.2))
    result = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    assert result["start"]["steady"] is False
    assert result["feasible"] is False  # left out of the eta statistics
    assert result["infeasible_reason"].startswith("not judged: the plant is not steady")
    assert "still rising" in result["infeasible_reason"]


def test_a_steady_start_gets_no_warning(tmp_path, tank_config):
    planned = pipeline.plan(tank_config)
    result = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    assert result["start"]["steady"] is True
    assert not any("not steady" in w for w in result["warnings"])


# --------------------------------------------------------------------------- the FMU's own reason


def overflowing(tank_config, fmi_type="auto"):
    """An inflow step that the slow controller lets overflow the 1.9 m tank in the window."""
    tank_config["system"].update(
        parameters={"h_max": 1.9, "steady_start": 0, "h_start": 1.0}, fmi_type=fmi_type
    )
    tank_config["controller"].update(kp=1.0, ti=3000.0, u_min=20.0)
    tank_config["doe"]["disturbances"] = [
        {
            "variable": "q_in",
            "function": "step",
            "initial": 0.005,
            "final": {"min": 0.02, "max": 0.03},
        }
    ]
    return tank_config


@pytest.mark.parametrize("fmi_type", ["cs", "me"])  # the compiled loop and the Python loop
def test_a_failure_gives_the_fmus_message_and_the_inputs_of_the_step(
    tmp_path, tank_config, fmi_type
):

    planned = pipeline.plan(overflowing(tank_config, fmi_type))
    result = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    message = result["error"]["message"]
    assert "the FMU says: [ERROR] fmi2GetReal: the tank overflows: level 1.9" in message
    step = int(re.search(r"\(step (\d+)\)", message).group(1))
    assert f"the inputs of step {step - 1}: u = " in message and "q_in = 0.02" in message


def test_a_failure_in_the_steady_state_search_names_the_u_it_held(tmp_path, tank_config):
    tank_config["system"]["parameters"] = {"h_max": 1.25}
    planned = pipeline.plan(tank_config)
    result = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    assert "the search for the steady state" in result["error"]["message"]
    assert "u held at 0 % from t = 0 s" in result["error"]["message"]


def test_logging_is_switched_on_for_the_categories_that_tell_why(tank_fmu):
    info = fmu_description.describe_model(tank_fmu)
    assert info.log_categories == ("logAll", "logStatusError")
    assert fmu_description.debug_categories(info) == ["logStatusError"]


# --------------------------------------------------------------------------- port types


def first_scenario(config):
    planned = pipeline.plan(config)
    return pipeline.run_scenario(planned["config"], planned["scenarios"][0])


@pytest.mark.slow
def test_a_boolean_activate_input_held_true_lets_the_overwrite_act(
    tmp_path, overwrite_config, capsys
):
    overwrite_config["system"]["inputs"] = {"u_ove_activate": True}
    assert validate(tmp_path, overwrite_config, capsys)[0] == 0
    code, out = run(tmp_path, overwrite_config)
    assert code == 0
    scenarios = json.loads((out / "results.json").read_text())["scenarios"]
    assert all(s["status"] == "ok" and s["feasible"] for s in scenarios)
    # Steady at the initial setpoint: y = y_offset + K u, so u = (r - 288.15) / 0.2 %.
    r0 = scenarios[0]["parameters"]["setpoint.initial"]
    assert scenarios[0]["start"]["u"] == pytest.approx((r0 - 288.15) / 0.2, rel=1e-6)


def test_an_overwrite_without_its_activate_input_is_said_once_for_the_run(
    tmp_path, overwrite_config, capsys
):
    code, _ = run(tmp_path, overwrite_config)
    assert code == EXIT_NONE_ASSESSED  # every scenario infeasible: y never moves
    err = capsys.readouterr().err
    assert err.count("2 of 2 scenarios not assessed: y does not respond to u (u_ove)") == 1
    assert "set u_ove_activate true under system.inputs" in err


def test_a_boolean_input_switched_by_an_input_function(overwrite_config):
    # The overwrite is released at 1000 s: the actuator falls back to u_int = 0 % and y
    # settles at y_offset = 288.15 K whatever the controller does.
    overwrite_config["doe"]["disturbances"] = [
        {"variable": "u_ove_activate", "function": "step", "initial": 1, "final": 0, "time": 1000}
    ]
    result = first_scenario(overwrite_config)
    assert result["status"] == "ok"
    t = result["tested"]["trajectory"]["t"]
    y = result["tested"]["trajectory"]["y"]
    assert y[t.index(1000.0)] > 291.0
    assert y[-1] == pytest.approx(288.15 + (y[t.index(1000.0)] - 288.15) * math.exp(-500 / 120))


@pytest.mark.parametrize(
    "version, u, y",
    [
        ("3.0", "u_f32", "y_f32"),
        ("3.0", "u_i32", "y"),
        ("2.0", "u_i32", "y"),
        ("3.0", "u_ove", "y"),
    ],
)
def test_float32_and_integer_ports_run_like_float64_ones(
    overwrite_fmus, overwrite_config, version, u, y
):
    if u == "u_ove":
        overwrite_config["system"]["inputs"] = {"u_ove_activate": True}
    overwrite_config["system"].update(fmu=str(overwrite_fmus[version]), u=u, y=y)
    got = first_scenario(overwrite_config)
    overwrite_config["system"].update(fmu=str(overwrite_fmus["2.0"]), u="u_ove", y="y")
    overwrite_config["system"]["inputs"] = {"u_ove_activate": True}
    want = first_scenario(overwrite_config)
    assert got["status"] == "ok"
    # Single precision carries 7 digits; whole percent moves the steady output by <= 0.1 K.
    tol = 0.15 if u == "u_i32" else 1e-3
    assert got["start"]["y"] == pytest.approx(want["start"]["y"], abs=tol)
    ty, wy = got["tested"]["trajectory"]["y"], want["tested"]["trajectory"]["y"]
    assert max(abs(a - b) for a, b in zip(ty, wy, strict=True)) < (0.5 if u == "u_i32" else 1e-3)


@pytest.mark.slow
def test_an_integer_output_is_a_valid_y(tmp_path, overwrite_fmus, overwrite_config, capsys):
    overwrite_config["system"].update(fmu=str(overwrite_fmus["3.0"]), u="u_f32", y="y_i32")
    assert validate(tmp_path, overwrite_config, capsys)[0] == 0
    result = first_scenario(overwrite_config)
    assert result["status"] == "ok"
    assert all(v == round(v) for v in result["tested"]["trajectory"]["y"])


def test_a_boolean_cannot_be_u(tmp_path, overwrite_config, capsys):
    overwrite_config["system"]["u"] = "u_ove_activate"
    code, err = validate(tmp_path, overwrite_config, capsys)
    assert code == 2
    assert "'u_ove_activate' is a discrete input of type Boolean" in err
    assert "an input of this type can be held constant under system.inputs" in err


def test_the_stop_time_warning_quotes_the_runs_horizon(tank_config):
    # The tank declares a stop time of 3600 s; the initialization alone runs past it.
    tank_config["doe"]["n_scenarios"] = 1
    tank_config["system"]["parameters"] = {"h_max": 100.0}  # a closed valve fills it for long
    tank_config["simulation"].update(time=5000.0, initialization_time=4000.0)
    tank_config["simulation"]["reference"]["max_evaluations"] = 10
    result = first_scenario(tank_config)
    notes = [w for w in result["warnings"] if "stop time" in w]
    assert notes == [
        "tank.fmu declares a stop time of 3600 s; Loopcheck runs it to 5000 s and never passes "
        "a stop time to the FMU"
    ]


@pytest.mark.slow
def test_an_fmu_quirk_is_one_loopcheck_warning_not_a_python_one(
    tmp_path, tank_fmu, tank_config, capsys
):
    lax = rewrite(  # units used but not defined: strict validation fails, reading does not
        tank_fmu,
        tmp_path / "lax.fmu",
        md=lambda s: re.sub(r"<UnitDefinitions>.*?</UnitDefinitions>", "", s, flags=re.S),
    )
    tank_config["system"]["fmu"] = str(lax)
    code, _ = run(tmp_path, tank_config)
    assert code == 0
    err = capsys.readouterr().err
    assert err.count("warning: lax.fmu: the model description fails strict validation") == 1
    assert "FmuWarning" not in err and ".py:" not in err


# --------------------------------------------------------------------------- the step test's model


def test_the_step_test_separates_the_plants_own_motion(fopdt_config):
    # The bundled FOPDT (K = 0.5 K/%, T = 120 s, L = 20 s) started 10 K off its steady state
    # still moves at the step; being linear, the step's own response is the fitted one.
    fopdt_config["system"]["parameters"].update(steady_start=0, y_start=283.15)
    fopdt_config["doe"]["disturbances"] = []
    fopdt_config["simulation"]["initialization_time"] = 300.0
    fopdt_config["simulation"]["time"] = 1500.0
    result = first_scenario(fopdt_config)
    assert result["start"]["steady"] is False
    model = result["reference"]["plant_model"]
    assert model["reliable"] is True
    assert model["gain"] == pytest.approx(0.5, rel=0.01)
    assert model["time_constant"] == pytest.approx(120.0, rel=0.03)
    assert model["dead_time"] == pytest.approx(20.0, abs=1.5)


def test_a_plant_that_does_not_respond_is_not_assessed_at_all(overwrite_config):
    result = first_scenario(overwrite_config)  # the overwrite is not activated
    assert result["status"] == "failed" and result["reference"] is None
    assert result["error"]["code"] == "plant_not_responding"


def test_a_step_response_that_has_not_settled_gets_no_model(fopdt_config):
    fopdt_config["system"]["parameters"]["T"] = 2000.0  # a window of 900 s shows its start
    fopdt_config["doe"]["disturbances"] = []
    result = first_scenario(fopdt_config)
    model = result["reference"]["plant_model"]
    assert model["reliable"] is False and "had not settled" in model["reason"]
    assert "gain" not in model


# --------------------------------------------------------------------------- units


@pytest.mark.slow
def test_the_units_of_y_and_u_come_from_the_model_description(tmp_path, tank_config, capsys):
    code, out = run(tmp_path, tank_config)
    assert code == 0
    assert "suggested PID: Kp = " in (text := capsys.readouterr().out) and " %/m, Ti" in text
    document = json.loads((out / "results.json").read_text())
    assert document["summary"]["units"] == {
        "y": "m",
        "u": "%",
        "kp": "%/m",
        "variables": {"q_in": "m3/s"},
    }
    report = (out / "report.html").read_text()
    assert "Kp (%/m)" in report and "proportional band Xp (m)" in report
    assert "Kp = 20.0 %/m" in report and "%/K" not in report


def test_a_temperature_loop_keeps_kelvin(fopdt_fmu):
    info = fmu_description.describe_model(fopdt_fmu)
    assert requirements.loop_units(info, y="y", u="u") == {"y": "K", "u": "%", "kp": "%/K"}
    # a scale other than 1 means the controller speaks percent
    assert requirements.loop_units(info, y="y", u="d", u_scale=0.01)["u"] == "%"


# --------------------------------------------------------------------------- model exchange


def test_model_exchange_follows_an_input_that_jumps_at_every_step(fopdt_fmu):
    # A first-order lag under a piecewise-constant input: exactly
    # x[k+1] = x[k] a + K u[k] (1 - a), a = exp(-h / T).
    system = fmu.open_system(fopdt_fmu, fmi_type="me", parameters={"K": 2.0, "T": 20.0, "L": 0.0})
    plant = system.bind(y="y", u="u")
    u = np.where(np.arange(201) % 2 == 0, 10.0, 0.0)
    u[0] = 0.0
    traj = cosim.run_open_loop(plant, u=u, t0=0.0, n_steps=200, h=1.0)
    a, x = math.exp(-1.0 / 20.0), [0.0]
    for k in range(200):
        x.append(x[-1] * a + 2.0 * u[k] * (1 - a))
    assert np.max(np.abs(traj.y - np.array(x))) < 1e-5


@pytest.mark.slow
def test_a_plant_that_still_swings_at_the_step_is_warned_not_judged_infeasible(tmp_path):
    # Started 1 m below the level it settles at (x = K u = 0.5 m for y = 1.5 m), at rest,
    # damped over about 2000 s: it still swings by about a metre through the last 60 s of a
    # 600 s initialization.
    path = build_test_fmu("oscillator", tmp_path)
    config = {
        "name": "swinging plant",
        "system": {"fmu": str(path), "y": "y", "u": "u", "parameters": {"x_start": -0.5}},
        "controller": {"type": "pid", "kp": 20.0, "ti": 300.0},
        "doe": {"n_scenarios": 1, "setpoint": {"function": "step", "initial": 1.5, "final": 2.0}},
        "simulation": {"time": 1500.0, "initialization_time": 600.0, "step": 1.0},
    }
    planned = pipeline.plan(config)
    result = pipeline.run_scenario(planned["config"], planned["scenarios"][0])
    assert result["start"]["steady"] is False
    assert result["start"]["swing"] > 0.1 and result["feasible"] is True
    note = next(w for w in result["warnings"] if "not steady" in w)
    assert f"swing {result['start']['swing']:.4g}" in note
