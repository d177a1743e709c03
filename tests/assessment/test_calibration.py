"""Calibration against a synthetic plant with known parameters (the bundled reheater with four
parameters changed), config checks and the command line."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from assessment import cli
from assessment.errors import ConfigError
from assessment.measured.calibration import Objective, Simulator, calibrate, model_version
from assessment.measured.calibration_config import load_calibration
from assessment.measured.synthetic import reheater_problem

HOURS = 12.0  # 6 h to calibrate, 6 h to validate (the bench runs 2 x 24 h)


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    return reheater_problem(tmp_path_factory.mktemp("synthetic"), hours=HOURS)


@pytest.fixture(scope="module")
def calibrated(problem):
    setup = load_calibration(problem["config"])
    return setup, calibrate(setup)


def true_nrmse(setup, values, interval):
    obj = Objective(Simulator.from_setup(setup), setup, [interval], setup.goals)
    return obj.nrmse(obj.simulate(values))


def hydraulics_only(problem) -> dict:
    """Day 1's first class alone: the pump characteristic against the flow."""
    config = copy.deepcopy(problem["config"])
    config["tuners"] = [t for t in config["tuners"] if t["name"] == "V_flow_max"]
    config["classes"] = config["classes"][:1]
    config["goals"] = [g for g in config["goals"] if g["name"] == "flow"]
    return config


# -- the acceptance set --------------------------------------------------------------------------


def test_the_trend_of_the_synthetic_plant_has_its_gaps_and_dst_change(problem):
    setup = load_calibration(problem["config"])
    assert len(setup.series.gaps) == 2
    assert any("repeats when daylight saving time ends" in n for n in setup.notes)


@pytest.mark.slow
def test_identifiable_parameters_are_recovered_within_5_percent(problem, calibrated):
    _, result = calibrated
    identified = {n: p for n, p in result["parameters"].items() if p["identifiable"]}
    assert {"V_flow_max", "Q_nom", "tau_air_sensor"} <= set(identified)
    for name, p in identified.items():
        assert p["value"] == pytest.approx(problem["true"][name], rel=0.05), name


@pytest.mark.slow
def test_the_pipe_heat_loss_is_reported_weakly_identifiable(calibrated):
    _, result = calibrated
    pipe = result["parameters"]["UA_pipe"]
    assert pipe["identifiable"] is False
    assert "standard errors" in pipe["reason"]


@pytest.mark.slow
def test_validation_nrmse_is_within_10_percent_of_the_true_parameters(problem, calibrated):
    setup, result = calibrated
    truth = true_nrmse(setup, problem["true"], setup.validation)
    for goal, value in result["nrmse"]["validation"].items():
        assert value <= 1.10 * truth[goal], goal


@pytest.mark.slow
def test_calibration_improves_on_the_start(calibrated):
    _, result = calibrated
    for goal, value in result["nrmse"]["calibration"].items():
        assert value < result["nrmse"]["start"][goal], goal


@pytest.mark.slow
def test_screening_ranks_the_coil_above_the_pipe_loss(calibrated):
    _, result = calibrated
    thermal = [row for row in result["screening"] if row["stage"] == "thermal"]
    ranking = [row["name"] for row in sorted(thermal, key=lambda row: row["rank"])]
    assert ranking.index("Q_nom") < ranking.index("UA_pipe")
    assert ranking[-1] == "UA_pipe"


@pytest.mark.slow
def test_the_second_class_keeps_what_the_first_fixed(calibrated):
    _, result = calibrated
    hydraulics, thermal = result["stages"]
    assert thermal["start"].keys().isdisjoint({"V_flow_max"})
    assert result["parameters"]["V_flow_max"]["value"] == hydraulics["values"]["V_flow_max"]
    assert result["model_version"]["parameters"]["V_flow_max"] == hydraulics["values"]["V_flow_max"]


def test_model_version_is_the_fmu_and_the_parameter_values():
    a = model_version("ab" * 32, {"x": 1.0, "y": 2.0})
    assert a == model_version("ab" * 32, {"y": 2.0, "x": 1.0})
    assert a["id"] != model_version("ab" * 32, {"x": 1.0, "y": 2.5})["id"]
    assert a["id"] != model_version("cd" * 32, {"x": 1.0, "y": 2.0})["id"]


# -- methods -------------------------------------------------------------------------------------


@pytest.mark.slow
def test_least_squares_is_deterministic(problem):
    setup = load_calibration(hydraulics_only(problem))
    first, second = calibrate(setup), calibrate(setup)
    assert first["parameters"] == second["parameters"]
    assert first["simulations"] == second["simulations"]


@pytest.mark.slow
def test_differential_evolution_reaches_the_least_squares_optimum(problem):
    setup = load_calibration(hydraulics_only(problem))
    lsq = calibrate(setup)["parameters"]["V_flow_max"]["value"]
    de = calibrate(setup, method="differential_evolution", max_evaluations=120)
    assert de["parameters"]["V_flow_max"]["value"] == pytest.approx(lsq, rel=0.01)


# -- config checks -------------------------------------------------------------------------------


def pointers(config: dict) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_calibration(config)
    return [i.pointer for i in info.value.issues]


def test_a_tuner_that_is_not_a_parameter(problem):
    config = hydraulics_only(problem)
    config["tuners"][0]["name"] = "T_air_out"
    assert "/tuners/0/name" in pointers(config)


def test_a_start_outside_the_bounds(problem):
    config = hydraulics_only(problem)
    config["tuners"][0]["start"] = 1.0
    assert pointers(config) == ["/tuners/0/start"]


def test_an_input_that_is_an_output(problem):
    config = hydraulics_only(problem)
    config["inputs"]["T_air_out"] = "pump"
    assert pointers(config) == ["/inputs/T_air_out"]


def test_a_point_missing_from_the_trend(problem):
    config = hydraulics_only(problem)
    config["goals"][0]["measured"] = "no such point"
    assert pointers(config) == ["/trend/file"]


def test_unknown_keys_are_named(problem):
    config = hydraulics_only(problem)
    config["tunerz"] = []
    assert pointers(config) == ["/tunerz"]


# -- command line --------------------------------------------------------------------------------


@pytest.mark.slow
def test_calibrate_command_writes_results_and_plot(problem, tmp_path, capsys):
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(hydraulics_only(problem)), encoding="utf-8")
    code = cli.main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert code == cli.EXIT_OK
    result = json.loads((tmp_path / "out" / "results.json").read_text())
    assert result["model_version"]["fmu_sha256"] == result["fmu_sha256"]
    assert "V_flow_max" in result["model_version"]["parameters"]
    page = (tmp_path / "out" / "calibration.html").read_text(encoding="utf-8")
    assert len(page) > 100_000
    assert "Screening of the tuners (local effects from the fit&#x27;s first Jacobian)" in page
    assert "<td>hydraulics</td><td>1. V_flow_max</td>" in page
    assert '"name":"mu*"' in page and '"name":"sigma"' not in page  # no spread from one point
    assert (tmp_path / "out" / "fit.csv").read_text().startswith("time,measured.flow")
    out = capsys.readouterr().out
    assert "V_flow_max =" in out
    assert "screening [hydraulics] 1. V_flow_max: mu* " in out
    assert result["screening"][0]["method"] == "jacobian"
    assert result["screening"][0]["simulations"] == 2  # the start and one step: the fit's too


def test_calibrate_command_rejects_a_bad_config(tmp_path, capsys):
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps({"trend": {"file": "x.csv"}}), encoding="utf-8")
    code = cli.main(["calibrate", str(path), "--out", str(tmp_path / "out")])
    assert code == cli.EXIT_INVALID
    assert "/inputs" in capsys.readouterr().err


# -- independent expectations on the FOPDT model -------------------------------------------------


def fopdt_problem(tmp_path, *, n: int = 400, sigma: float = 0.05) -> tuple[dict, np.ndarray]:
    """The FOPDT FMU (K = 0.5 K/%, T = 120 s, L = 20 s) on varying u; measured y with white
    noise of sigma; y_offset (true 288.15 K) is the tuner. Returns the config and the noise."""
    from models import fmu_path

    h = 10.0
    rng = np.random.default_rng(3)
    u = np.repeat(rng.uniform(10.0, 90.0, n // 20 + 1), 20)[:n]
    t = h * np.arange(n)
    params = {"K": 0.5, "T": 120.0, "L": 20.0}
    sim = Simulator(fmu_path("fopdt"), t=t, inputs={"u": u}, outputs=["y"], fixed=params)
    clean = sim.run({"y_offset": 288.15}, 0, n)["y"]
    noise = rng.normal(0.0, sigma, n)
    lines = ["time,u,y"] + [
        f"{ti:.0f},{ui:.6f},{yi:.9f}" for ti, ui, yi in zip(t, u, clean + noise, strict=True)
    ]
    (tmp_path / "fopdt.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    config = {
        "fmu": str(fmu_path("fopdt")),
        "parameters": params,
        "trend": {"file": str(tmp_path / "fopdt.csv")},
        "step": h,
        "warmup": 0.0,
        "inputs": {"u": "u"},
        "goals": [{"measured": "y", "simulated": "y"}],
        "tuners": [{"name": "y_offset", "bounds": [280.0, 300.0], "start": 285.0}],
        "screening": False,
    }
    return config, noise


def test_simulator_matches_a_plain_fmpy_loop(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from models import fmu_path

    path = fmu_path("fopdt")
    u = np.linspace(0.0, 100.0, 50)
    sim = Simulator(path, t=5.0 * np.arange(50), inputs={"u": u}, outputs=["y"], fixed={})
    ours = sim.run({"K": 0.7}, 0, 50)["y"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(path)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="plain",
    )
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr["K"]], [0.7])
    slave.enterInitializationMode()
    slave.setReal([vr["u"]], [u[0]])
    slave.exitInitializationMode()
    plain = [slave.getReal([vr["y"]])[0]]
    for k in range(49):
        slave.setReal([vr["u"]], [u[k]])
        slave.doStep(5.0 * k, 5.0)
        plain.append(slave.getReal([vr["y"]])[0])
    slave.terminate()
    slave.freeInstance()
    assert ours.tolist() == pytest.approx(plain, abs=1e-12)


def test_an_offset_is_fitted_as_the_mean_with_the_standard_error_of_a_mean(tmp_path):
    # y_sim depends on y_offset linearly with slope 1: the least-squares estimate is the true
    # offset plus the mean of the noise, its standard error the sample std / sqrt(n).
    config, noise = fopdt_problem(tmp_path)
    result = calibrate(load_calibration(config))
    p = result["parameters"]["y_offset"]
    assert p["value"] == pytest.approx(288.15 + noise.mean(), abs=1e-6)
    expected = np.std(noise, ddof=1) / np.sqrt(noise.size)
    assert p["standard_error"] == pytest.approx(expected, rel=1e-3)
    assert p["identifiable"] is True
