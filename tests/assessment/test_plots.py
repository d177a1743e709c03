"""Figures build from hand-made results and hold the expected data; the report is offline."""

from __future__ import annotations

import json
import re

import numpy as np
import plotly.graph_objects as go
import pytest

from assessment.report import labels
from assessment.report.figure_html import figure_json
from assessment.report.html import report_html
from assessment.report.plots import (
    downsample,
    eta_over_parameters_figure,
    eta_over_parameters_spec,
    eta_over_scenarios_figure,
    eta_over_scenarios_spec,
    step_response_figure,
    step_response_spec,
)

T_STEP = 1800.0
NAMES = ["setpoint.initial", "setpoint.final", "T_air_in.value"]


def trajectory(r0: float, r1: float, speed: float, u_level: float) -> dict:
    t = T_STEP + 60.0 * np.arange(11)  # 10 minutes after the step
    y = r1 - (r1 - r0) * np.exp(-speed * (t - T_STEP))
    return {
        "t": t.tolist(),
        "y": y.tolist(),
        "r": [r1] * 11,
        "u": [u_level] * 11,
        "z": {"T_air_in": [291.55] * 11},
        "outputs": {},
    }


def scenario(index: int, eta: float | None, kp: float, status: str = "ok") -> dict:
    params = dict(zip(NAMES, [291.5 + index, 297.0, 291.55 - index], strict=True))
    if status != "ok":
        return {
            "index": index,
            "parameters": params,
            "status": status,
            "error": {"code": "simulation_failed", "message": "solver diverged at t=1900"},
            "warnings": [],
            "tested": None,
            "reference": None,
            "eta": None,
        }
    return {
        "index": index,
        "parameters": params,
        "status": "ok",
        "error": None,
        "warnings": [],
        "tested": {
            "kpis": {
                "itae": 869501.0,
                "rise_time": 1500.0,
                "settling_time": None,
                "overshoot": 0.0,
            },
            "trajectory": trajectory(291.5, 297.0, 0.0005, 30.0),
        },
        "reference": {
            "kp": kp,
            "ti": 120.0,
            "td": 2.0,
            "fun": 9064.0,
            "nfev": 150,
            "success": True,
            "message": "",
            "on_bound": ["kp"],
            "kpis": {"itae": 9064.0},
            "trajectory": trajectory(291.5, 297.0, 0.01, 65.0),
        },
        "eta": eta,
    }


def make_results() -> dict:
    """A results.json of three scenarios (two assessed, one failed), numbers chosen by hand."""
    scenarios = [scenario(0, 0.0104, 20.0), scenario(1, 0.5, 5.0), scenario(2, None, 1.0, "failed")]
    return {
        "config": {
            "name": "Reheater <pump> loop",
            "system": {"fmu": "reheater.fmu", "y": "T_air_out", "u": "pump_speed"},
            "controller": {
                "type": "pid",
                "kp": 1.2,
                "ti": 130.0,
                "td": 0.0,
                "u_min": 0.0,
                "u_max": 100.0,
                "action": "direct",
            },
            "doe": {
                "n_scenarios": 3,
                "method": "lhs",
                "seed": 0,
                "setpoint": {
                    "function": "step",
                    "initial": {"min": 290, "max": 298},
                    "final": {"min": 290, "max": 298},
                },
                "disturbances": [
                    {
                        "function": "constant",
                        "variable": "T_air_in",
                        "value": {"min": 285, "max": 295},
                    }
                ],
            },
            "simulation": {"time": 3600.0, "initialization_time": T_STEP, "step": 1.0},
            "kpi": {"index": "itae"},
        },
        "version": "0.1.0",
        "fmu_sha256": "ab" * 32,
        "seed": 0,
        "parameter_names": NAMES,
        "scenarios": scenarios,
        "summary": {
            "n_scenarios": 3,
            "n_ok": 2,
            "n_failed": 1,
            "kpi": "itae",
            "eta": {"mean": 0.2552, "median": 0.2552, "min": 0.0104, "max": 0.5},
            "worst_cases": [0, 1],
            "cluster": {"kp": 10.0, "ti": 120.0, "td": 2.0, "members": [0, 1]},
            "suggestion": {
                "kp": 11.25,
                "ti": 300.0,
                "td": 0.0,
                "td_dropped": True,
                "vendor": {"xp": 8.888888, "tn": 300.0, "tv": 0.0},
            },
            "verification": {
                "scenarios": [
                    {
                        "index": 0,
                        "kpi_tested": 358.66,
                        "kpi_suggested": 54.01,
                        "improvement": 0.8494,
                    }
                ],
                "mean_improvement": 0.8494,
                "median_improvement": 0.8494,
            },
        },
    }


@pytest.fixture
def results() -> dict:
    return make_results()


def trace(figure: go.Figure, name_part: str):
    matches = [t for t in figure.data if name_part in (t.name or "")]
    assert matches, f"no trace named like {name_part!r} in {[t.name for t in figure.data]}"
    return matches[0]


# -- downsample ----------------------------------------------------------------------------------


def test_downsample_keeps_peaks_and_ends_within_max_points():
    t = np.arange(10_000.0)
    a = np.sin(t / 500.0)
    b = np.zeros_like(t)
    b[4321] = 7.0  # a one-sample spike
    b[777] = -3.0
    td, ad, bd = downsample(t, a, b, max_points=600)
    assert td.size <= 600
    assert td[0] == 0.0 and td[-1] == 9999.0
    assert 7.0 in bd and -3.0 in bd and 4321.0 in td
    assert ad.max() == a.max() and ad.min() == a.min()
    assert np.all(np.diff(td) > 0)
    assert np.array_equal(ad, a[td.astype(int)])  # values stay paired with their times


def test_downsample_leaves_short_series_alone():
    t, y = downsample([0.0, 1.0, 2.0], [5.0, 6.0, 7.0], max_points=10)
    assert t.tolist() == [0.0, 1.0, 2.0] and y.tolist() == [5.0, 6.0, 7.0]


# -- figures -------------------------------------------------------------------------------------


def test_step_response_figure_holds_r_y_and_u_of_both_runs(results):
    s = results["scenarios"][0]
    figure = step_response_figure(s, t_step=T_STEP)
    assert len(figure.data) == 5
    r = trace(figure, "setpoint")
    assert list(r.y) == [297.0] * 11
    y_tested = trace(figure, "y, tested")
    assert list(y_tested.x) == pytest.approx(list(range(11)))  # minutes since the step
    assert list(y_tested.y) == pytest.approx(s["tested"]["trajectory"]["y"])
    assert list(trace(figure, "u, optimal").y) == [65.0] * 11
    assert trace(figure, "u, tested").yaxis == "y2"  # below, on the second axis
    assert "Kp 20" in trace(figure, "y, optimal").name


def test_step_response_without_reference_shows_the_tested_run():
    s = scenario(0, None, 1.0)
    s["reference"] = None
    figure = step_response_figure(s)
    assert [t.name for t in figure.data] == [
        "setpoint r",
        "y, tested controller",
        "u, tested controller",
    ]
    assert figure.data[1].x[0] == 0.0  # t_step defaults to the first sample


def test_eta_over_parameters_skips_failed_scenarios(results):
    figure = eta_over_parameters_figure(results["scenarios"])
    (points,) = figure.data
    assert isinstance(points, go.Scatter3d)
    assert list(points.x) == [20.0, 5.0] and list(points.y) == [120.0, 120.0]
    assert list(points.z) == [2.0, 2.0]
    assert list(points.marker.color) == [0.0104, 0.5]


def test_eta_over_three_scenario_parameters_is_3d_with_failed_ones_grey(results):
    figure = eta_over_scenarios_figure(results["scenarios"], NAMES)
    ok = trace(figure, "scenarios")
    assert isinstance(ok, go.Scatter3d)
    assert list(ok.x) == [291.5, 292.5] and list(ok.z) == [291.55, 290.55]
    assert list(ok.marker.color) == [0.0104, 0.5]
    assert list(trace(figure, "failed").x) == [293.5]


def test_eta_over_two_and_one_parameters(results):
    two = eta_over_scenarios_figure(results["scenarios"], NAMES[:2])
    assert isinstance(two.data[0], go.Scatter) and list(two.data[0].y) == [297.0, 297.0]
    one = eta_over_scenarios_figure(results["scenarios"], NAMES[:1])
    assert list(one.data[0].x) == [291.5, 292.5] and list(one.data[0].y) == [0.0104, 0.5]
    none = eta_over_scenarios_figure(results["scenarios"], [])
    assert list(none.data[0].x) == [0, 1]


def test_the_unvalidated_figure_json_is_what_plotly_validation_makes_of_it(results):
    """The report serialises the specs without plotly's validation: they must already be in
    the form validation gives them (template expanded, colour scales as lists, arrays typed)."""
    scenarios = results["scenarios"]
    failed_only = [scenario(0, None, 1.0, "failed")]
    specs = [
        step_response_spec(scenarios[0], t_step=T_STEP),
        step_response_spec({**scenarios[1], "reference": None}, title="<b>x</b>", max_points=4),
        eta_over_parameters_spec(scenarios),
        eta_over_parameters_spec([]),
        *(eta_over_scenarios_spec(scenarios, NAMES[:n]) for n in range(4)),
        eta_over_scenarios_spec(scenarios, [*NAMES, "setpoint.time"]),
        eta_over_scenarios_spec(failed_only, NAMES),
        eta_over_scenarios_spec(failed_only, NAMES[:2]),
    ]
    for spec in specs:
        assert figure_json(spec) == go.Figure(spec).to_dict()
    assert isinstance(specs[0]["data"][0]["x"], np.ndarray)  # the spec itself is left alone


# -- report --------------------------------------------------------------------------------------


def test_report_inlines_plotly_and_loads_nothing_from_outside(results):
    page = report_html(results)
    assert "plotly.js v" in page and len(page) > 1_000_000  # the bundle itself
    assert not re.search(r"<script[^>]*\bsrc\s*=", page)
    assert not re.search(r"<link[^>]*\bhref\s*=\s*[\"']?https?:", page)
    assert page.count("Plotly.newPlot") == 3


def test_report_figures_are_the_validated_figures(results):
    page = report_html(results)
    decoder = json.JSONDecoder()
    embedded = []
    for match in re.finditer(r"Plotly\.newPlot\(\s*\"[^\"]+\",\s*", page):
        data, end = decoder.raw_decode(page, match.end())
        layout, _ = decoder.raw_decode(page, page.index("{", end))
        embedded.append({"data": data, "layout": layout})
    worst = results["scenarios"][0]
    titles = {n: f"{labels.parameter_label(n)} (K)" for n in NAMES[:2]}
    expected = [
        step_response_figure(worst, t_step=T_STEP, y_unit="K").to_dict(),
        eta_over_parameters_figure(results["scenarios"]).to_dict(),
        eta_over_scenarios_figure(
            results["scenarios"], NAMES, axis_titles={**titles, "T_air_in.value": "T_air_in"}
        ).to_dict(),
    ]
    assert embedded == json.loads(json.dumps(expected))
    assert expected[0]["layout"]["title"]["text"] == "Step response, scenario 0 (η = 0.0104)"


def test_report_holds_the_key_numbers_and_escapes_text(results):
    page = report_html(results)
    assert "Reheater &lt;pump&gt; loop" in page and "<pump>" not in page
    assert "achieves 26 % of what" in page  # mean eta 0.2552
    assert "The worst situation reaches 1 %" in page  # eta 0.0104
    assert "falls by 85 % on average" in page  # mean verified improvement
    # Kp 11.25, Xp 8.889, Tn 300 suggested, rounded as the pages round (labels.num)
    assert "11.2" in page and "8.89" in page and "300" in page and "8.889" not in page
    assert "83.3" in page  # Xp of the tested controller: 100 / 1.2
    assert "<td>869,501</td><td>9,064</td>" in page  # worst case ITAE tested / optimal
    assert "solver diverged at t=1900" in page  # the failed scenario and its message
    assert "Td is set to 0" in page


def test_report_of_an_empty_result_still_renders():
    page = report_html({})
    assert "No scenario was assessed successfully" in page
    assert "plotly.js v" in page
