"""What the default calibration costs: every simulation it runs (screening, fit, uncertainty,
start, calibration and validation NRMSE), counted at the FMU by its initialisations, on the
case of bench/bench_calibration.py: the synthetic reheater, 2 x 24 h, four tuners in one class
on day 1, day 2 for validation."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from assessment.fmi.fmu import FmuSystem
from assessment.measured.calibration import Objective, Simulator, calibrate
from assessment.measured.calibration_config import load_calibration
from assessment.measured.synthetic import reheater_problem


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    return reheater_problem(tmp_path_factory.mktemp("cost"), hours=48.0)


def bench_case(problem) -> dict:
    config = copy.deepcopy(problem["config"])
    config["classes"] = [{"name": "all tuners", "start": 0.0, "stop": 86400.0}]
    return config


@pytest.fixture
def initialisations(monkeypatch):
    """Counts FmuSystem.initialize: each simulation of a gap-free segment starts with one."""
    calls = []
    real = FmuSystem.initialize

    def counting(self, **kwargs):
        calls.append(kwargs["t0"])
        return real(self, **kwargs)

    monkeypatch.setattr(FmuSystem, "initialize", counting)
    return calls


@pytest.mark.slow
def test_the_default_calibration_spends_at_most_35_simulations(problem, initialisations):
    setup = load_calibration(bench_case(problem))
    cls = setup.classes[0]
    segments = Objective(Simulator.from_setup(setup), setup, [(cls.start, cls.stop)], setup.goals)
    per_day = len(segments.segments)
    assert per_day == 2  # day 1 has one gap
    del initialisations[:]
    result = calibrate(setup)
    # day 1 twice per simulation, day 2 (validation) once more at the end
    assert len(initialisations) == result["segment_runs"]
    validation = Objective(Simulator.from_setup(setup), setup, [setup.validation], setup.goals)
    simulations = (result["segment_runs"] - len(validation.segments)) / per_day + 1
    assert simulations == result["simulations"] <= 35
    assert result["screening"][0]["method"] == "jacobian"
    # the trend is a BMS export in degC and m3/h; the changed parameters come back within 5 %
    header = problem["trend"].read_text(encoding="utf-8").splitlines()[0]
    assert "air out [degC]" in header and "flow [m3/h]" in header
    assert result["stages"][0]["uncertainty"]["simulations"] == 0  # the fit's last Jacobian
    identified = {n for n, p in result["parameters"].items() if p["identifiable"]}
    assert {"V_flow_max", "Q_nom", "tau_air_sensor"} <= identified
    for name in identified:
        assert result["parameters"][name]["value"] == pytest.approx(
            problem["true"][name], rel=0.05
        ), name


@pytest.mark.slow
def test_the_local_screening_is_the_change_of_the_goals_per_range_at_the_start(problem):
    setup = load_calibration({**bench_case(problem), "max_evaluations": 1})
    result = calibrate(setup)
    cls = setup.classes[0]
    obj = Objective(Simulator.from_setup(setup), setup, [(cls.start, cls.stop)], setup.goals)
    start = {t.name: t.start for t in setup.tuners}
    for row in result["screening"]:
        t = setup.tuner(row["name"])
        h = 1e-4 * (t.high - t.low)  # central, in FMU units: not the fit's forward step
        up = obj.residuals_of(obj.simulate({**start, t.name: t.start + h}))
        down = obj.residuals_of(obj.simulate({**start, t.name: t.start - h}))
        expected = float(np.linalg.norm(up - down) / (2 * h) * (t.high - t.low))
        assert row["mu_star"] == pytest.approx(expected, rel=0.05), row["name"]
    assert [r["name"] for r in result["screening"]][-1] == "UA_pipe"
    assert result["screening"][0]["simulations"] == len(setup.tuners) + 1
