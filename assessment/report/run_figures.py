"""A run's figures as every surface draws them: report.html, the results page and the facility
manager's report take their specs from here, so they share traces, titles, axis titles and units
(``assessment.report.labels``); :func:`step_scenario` says whose step response they open with.
The specs are ``assessment.report.plots``'s ({"data", "layout"}, not validated)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from assessment.report import labels
from assessment.report.plots import (
    OPTIMAL_COLOUR,
    TESTED_COLOUR,
    _number,
    _usable,
    eta_over_parameters_spec,
    eta_over_scenarios_spec,
    step_response_spec,
)


def step_scenario(results: Mapping[str, Any]) -> dict | None:
    """The scenario whose step response a report and the results page open with: the first
    worst case that counts in η, else the counted one of the lowest η, else the first."""
    scenarios = list(results.get("scenarios") or [])
    by_index = {s.get("index"): s for s in scenarios}
    for i in (results.get("summary") or {}).get("worst_cases") or []:
        if i in by_index and _usable(by_index[i]):
            return by_index[i]
    counted = [s for s in scenarios if _usable(s)]
    if counted:
        return min(counted, key=lambda s: _number(s["eta"]))
    return scenarios[0] if scenarios else None


def run_step_spec(
    scenario: dict,
    results: Mapping[str, Any],
    *,
    variable_units: Mapping[str, str | None] | None = None,
) -> dict:
    """The step response of ``scenario`` of the run ``results`` (results.json's "config" and
    "summary" are read), x from the step at the initialization time, y in the run's unit of y
    (``labels.run_units``, ``variable_units`` filling what the summary does not say)."""
    units = labels.run_units(results, variable_units)
    t_step = _number(
        ((results.get("config") or {}).get("simulation") or {}).get("initialization_time")
    )
    return step_response_spec(scenario, t_step=t_step, y_unit=units["y"] or "")


def run_eta_specs(
    results: Mapping[str, Any],
    *,
    variable_units: Mapping[str, str | None] | None = None,
) -> dict[str, dict]:
    """η over the optimal PID parameters ("eta_params", Kp in the run's [u]/[y]) and over the
    scenario parameters ("eta_scenarios", axis titles with units) of the run ``results``."""
    units = labels.run_units(results, variable_units)
    scenarios = list(results.get("scenarios") or [])
    names = list(results.get("parameter_names") or [])
    return {
        "eta_params": eta_over_parameters_spec(scenarios, kp_unit=units["kp"]),
        "eta_scenarios": eta_over_scenarios_spec(
            scenarios, names, axis_titles=labels.parameter_titles(names, units)
        ),
    }


def comparison_spec(
    a_label: str, b_label: str, pairs: Sequence[tuple[int, float | None, float | None]]
) -> dict:
    """η per scenario of two assessments side by side (``pairs``: index, η of A, η of B)."""
    xs = [p[0] for p in pairs]
    return {
        "data": [
            {
                "marker": {"color": colour},
                "name": label,
                "x": xs,
                "y": [p[k] for p in pairs],
                "type": "bar",
            }
            for k, label, colour in ((1, a_label, TESTED_COLOUR), (2, b_label, OPTIMAL_COLOUR))
        ],
        "layout": {
            "barmode": "group",
            "template": "plotly_white",
            "title": {"text": "η per scenario"},
            "xaxis": {"title": {"text": "scenario"}},
            "yaxis": {"title": {"text": "η = KPI optimal / KPI tested"}},
            "legend": {"orientation": "h", "y": -0.2},
            "margin": {"l": 60, "r": 20, "t": 50, "b": 40},
        },
    }
