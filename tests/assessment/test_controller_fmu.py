"""A controller FMU as the controller under test: the bundled pid against the built-in PID in
closed loop, its bumpless start, feed-forward, mapping errors, and whole assessments."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

import models
from assessment import pipeline
from assessment.cli import main
from assessment.config.loading import load_config
from assessment.errors import ConfigError, FmuError
from assessment.fmi import fmu
from assessment.fmi.bound import BoundFmu
from assessment.loop import cosim
from assessment.loop.controller_fmu import ControllerMapping, FmuController, open_controller_fmu
from assessment.loop.controllers import PidController

VERSIONS = ("2.0", "3.0")
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "fopdt-controller-fmu.json"


def fmu_controller(version: str = "2.0", *, z=None, initial_output="u_start", **parameters):
    system = fmu.open_system(models.fmu_path("pid", fmi_version=version), fmi_type="cs")
    mapping = ControllerMapping(
        u="u", r="r", y="y", z=z or {}, parameters=parameters, initial_output=initial_output
    )
    return FmuController(system, mapping, h=1.0)


def plant(fopdt_fmu, **parameters) -> BoundFmu:
    """The FOPDT as the plant, bound to the loop: the loop's port onto it."""
    system = fmu.open_system(
        fopdt_fmu,
        fmi_type="cs",
        parameters={"K": 0.5, "T": 60.0, "L": 10.0, "y_offset": 288.15, **parameters},
    )
    return system.bind(y="y", u="u")


def closed_loop(port, controller, r, *, u0, r_before, z=None) -> cosim.Trajectory:
    return cosim.simulate(
        port,
        controller,
        t0=0.0,
        n_steps=len(r) - 1,
        h=1.0,
        r=r,
        z=z,
        u0=u0,
        r_before=r_before,
    )


def setpoints(n: int, *steps: tuple[int, float]) -> np.ndarray:
    r = np.empty(n + 1)
    for k, value in steps:
        r[k:] = value
    return r


# Vendor terms (FMU parameters), the same PID in the built-in terms (Kp = 100 / Xp), the plant,
# the setpoint steps (step index, value) and whether the output saturates on the way.
CASES = {
    "PI, clamping, saturating both ways": (
        {"Xp": 20.0, "Tn": 90.0},
        {"kp": 100.0 / 20.0, "ti": 90.0},
        {},
        [(0, 330.0), (300, 296.0)],
        True,
    ),
    "PID, back-calculation, narrow limits": (
        {
            "Xp": 25.0,
            "Tn": 80.0,
            "Tv": 20.0,
            "N": 8.0,
            "anti_windup": 2,
            "u_min": 10.0,
            "u_max": 80.0,
        },
        {
            "kp": 100.0 / 25.0,
            "ti": 80.0,
            "td": 20.0,
            "derivative_filter": 8.0,
            "anti_windup": "back_calculation",
            "u_min": 10.0,
            "u_max": 80.0,
        },
        {},
        [(0, 310.0), (200, 300.0)],
        True,
    ),
    "PI, reverse action, no anti-windup": (
        {"Xp": 10.0, "Tn": 120.0, "reverse_action": 1, "anti_windup": 0},
        {"kp": 100.0 / 10.0, "ti": 120.0, "action": "reverse", "anti_windup": "none"},
        {"K": -0.5, "y_offset": 320.0},
        [(0, 300.0), (250, 285.0)],
        True,
    ),
    "P with a derivative, no integral": (
        {"Xp": 20.0, "Tn": 0.0, "Tv": 15.0},
        {"kp": 100.0 / 20.0, "ti": None, "td": 15.0},
        {},
        [(0, 302.0)],
        False,
    ),
}


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("case", list(CASES))
def test_the_fmu_gives_the_trajectory_of_the_builtin_pid(fopdt_fmu, case, version):
    vendor, builtin, plant_parameters, steps, saturates = copy.deepcopy(CASES[case])
    port = plant(fopdt_fmu, **plant_parameters)
    n, u0 = 500, 20.0
    y0 = plant_parameters.get("y_offset", 288.15) + plant_parameters.get("K", 0.5) * u0
    r = setpoints(n, *steps)
    kp, ti = builtin.pop("kp"), builtin.pop("ti")
    pid = PidController(kp, ti, h=1.0, **builtin)
    reference = closed_loop(port, pid, r, u0=u0, r_before=y0)
    under_test = closed_loop(port, fmu_controller(version, **vendor), r, u0=u0, r_before=y0)
    np.testing.assert_allclose(under_test.u, reference.u, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(under_test.y, reference.y, rtol=1e-9, atol=1e-9)
    assert np.ptp(reference.u) > 5.0  # the loop does move
    at_limit = (reference.u == pid.u_min) | (reference.u == pid.u_max)
    assert at_limit.any() == saturates


def test_bumpless_start_holds_the_steady_output(fopdt_fmu):
    port = plant(fopdt_fmu)
    u0 = 37.3
    y0 = 288.15 + 0.5 * u0  # the plant's steady start
    traj = closed_loop(
        port, fmu_controller(Xp=10.0, Tn=60.0, Tv=5.0), np.full(101, y0), u0=u0, r_before=y0
    )
    np.testing.assert_allclose(traj.u, u0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.y, y0, rtol=0, atol=1e-9)


def test_a_setpoint_step_at_the_start_acts_through_p_at_once(fopdt_fmu):
    port = plant(fopdt_fmu)
    u0, y0 = 30.0, 288.15 + 0.5 * 30.0
    traj = closed_loop(
        port, fmu_controller(Xp=25.0, Tn=60.0), np.full(11, y0 + 2.0), u0=u0, r_before=y0
    )
    assert traj.u[0] == pytest.approx(u0 + 4.0 * 2.0, rel=1e-12)


def test_without_an_initial_output_the_fmu_starts_from_its_own_state(fopdt_fmu):
    port = plant(fopdt_fmu)
    u0, y0 = 30.0, 288.15 + 0.5 * 30.0
    traj = closed_loop(
        port,
        fmu_controller(initial_output=None, Xp=25.0, Tn=60.0),
        np.full(11, y0),
        u0=u0,
        r_before=y0,
    )
    assert traj.u[0] == pytest.approx(0.0, abs=1e-12)  # u_start keeps its start value 0


def _vendor_pid(r, y, z, *, kp, ci, kz, u0):
    """A second implementation of the PI with clamping and feed-forward, over recorded series."""
    integral, z0 = u0 - kp * (r[0] - y[0]), z[0]
    out = []
    for rk, yk, zk in zip(r, y, z, strict=True):
        e = rk - yk
        v = kp * e + integral + kz * (zk - z0)
        u = min(max(v, 0.0), 100.0)
        if not ((v > 100.0 and e > 0) or (v < 0.0 and e < 0)):
            integral += ci * e
        out.append(u)
    return np.array(out)


def test_feed_forward_takes_the_mapped_disturbance(fopdt_fmu):
    port = plant(fopdt_fmu)
    n, u0 = 300, 40.0
    y0 = 288.15 + 0.5 * u0
    d = np.where(np.arange(n + 1) >= 100, 4.0, 0.0)
    controller = fmu_controller(z={"d": "z"}, Xp=50.0, Tn=100.0, K_z=-2.0)
    traj = closed_loop(port, controller, np.full(n + 1, y0), u0=u0, r_before=y0, z={"d": d})
    expected = _vendor_pid(traj.r, traj.y, traj.z["d"], kp=2.0, ci=0.02, kz=-2.0, u0=u0)
    np.testing.assert_allclose(traj.u, expected, rtol=1e-12, atol=1e-9)
    assert traj.u[100] - traj.u[99] == pytest.approx(-8.0, rel=1e-9)  # the load acts at once


# --------------------------------------------------------------------------- configs


@pytest.fixture
def fmu_config(fopdt_config):
    cfg = copy.deepcopy(fopdt_config)
    cfg["controller"] = {
        "type": "fmu",
        "fmu": "pid",
        "u": "u",
        "r": "r",
        "y": "y",
        "initial_output": "u_start",
        "parameters": {"Xp": 100.0, "Tn": 400.0},
    }
    cfg["doe"]["n_scenarios"] = 2
    cfg["simulation"]["reference"]["max_evaluations"] = 30
    return cfg


def issues_of(config) -> dict[str, str]:
    with pytest.raises(ConfigError) as info:
        load_config(config)
    return {i.pointer: i.message for i in info.value.issues}


def test_the_example_config_is_valid():
    cfg = load_config(EXAMPLE)
    assert cfg.controller_type == "fmu" and cfg.controller["fmu"] == "pid"


def test_bad_names_are_config_errors_with_close_matches(fmu_config):
    c = fmu_config["controller"]
    c.update(u="uu", r="u", parameters={"xp": 10.0}, initial_output="u_strat")
    issues = issues_of(fmu_config)
    assert "'uu'" in issues["/controller/u"] and "'u'" in issues["/controller/u"]
    assert "not a float input" in issues["/controller/r"]
    assert "'Xp'" in issues["/controller/parameters/xp"]
    assert "'u_start'" in issues["/controller/initial_output"]


def test_u_must_be_an_output(fmu_config):
    fmu_config["controller"]["u"] = "r"
    assert "not an output" in issues_of(fmu_config)["/controller/u"]


def test_z_maps_disturbances_of_the_doe(fmu_config):
    fmu_config["controller"]["z"] = {"dd": "z"}
    assert "'d'" in issues_of(fmu_config)["/controller/z/dd"]


def test_an_unknown_bundled_controller_names_the_known_ones(fmu_config):
    fmu_config["controller"]["fmu"] = "pdi"
    assert "'pid'" in issues_of(fmu_config)["/controller/fmu"]


def test_opening_with_bad_names_raises_fmu_error(fmu_config):
    fmu_config["controller"]["y"] = "Y"
    fmu_config["controller"]["parameters"] = {"Tn ": 1.0}
    cfg = load_config(fmu_config, check_model=False)
    with pytest.raises(FmuError) as info:
        open_controller_fmu(cfg, h=1.0)
    assert info.value.code == "fmu_variable_unknown"
    pointers = {i.pointer: i.message for i in info.value.issues}
    assert "'y'" in pointers["/controller/y"] and "'Tn'" in pointers["/controller/parameters/Tn "]


def test_a_sample_time_that_is_not_the_step_fails_the_scenario_clearly(fmu_config):
    fmu_config["controller"]["parameters"]["Ts"] = 2.0
    planned = pipeline.plan(fmu_config)
    result = pipeline.run_tested(planned["config"], planned["scenarios"][0])
    assert result["status"] == "failed"
    assert "pid.fmu" in result["error"]["message"]
    assert "sample time Ts = 2 s" in result["error"]["message"]


def _run_cli(tmp_path, config, name) -> dict:
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(config))
    assert main(["run", str(path), "--out", str(tmp_path / name), "--quiet"]) == 0
    return json.loads((tmp_path / name / "results.json").read_text())


@pytest.mark.slow
def test_an_assessment_of_the_example_equals_the_builtin_pid(tmp_path, capsys):
    """The example config through the command line; the same PI built in gives the same tested
    KPIs, and eta, the suggestion and its verification come out."""
    example = json.loads(EXAMPLE.read_text())
    example["doe"]["n_scenarios"] = 2
    example["simulation"]["reference"]["max_evaluations"] = 30
    vendor = example["controller"]["parameters"]
    builtin = copy.deepcopy(example)
    builtin["controller"] = {"type": "pid", "kp": 100.0 / vendor["Xp"], "ti": vendor["Tn"]}
    for tested in (example, builtin):
        tested.pop("description")
    got = _run_cli(tmp_path, example, "fmu")
    want = _run_cli(tmp_path, builtin, "pid")
    assert [s["status"] for s in got["scenarios"]] == ["ok", "ok"]
    for a, b in zip(got["scenarios"], want["scenarios"], strict=True):
        ka, kb = a["tested"]["kpis"], b["tested"]["kpis"]
        assert set(ka) == set(kb)
        for key, value in kb.items():
            if value is None:
                assert ka[key] is None, key
            else:
                assert ka[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        assert a["eta"] is not None and 0 < a["eta"] <= 1
    summary = got["summary"]
    assert summary["suggestion"] is not None and summary["suggestion"]["kp"] > 0
    assert summary["verification"]["mean_improvement"] is not None
