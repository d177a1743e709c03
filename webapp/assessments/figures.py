"""The pages' plotly figures: the engine's figure builders, serialised for a <script> tag."""

from __future__ import annotations

import plotly.graph_objects as go

from assessment.report import plots

_ESCAPES = {ord("<"): "\\u003c", ord(">"): "\\u003e", ord("&"): "\\u0026"}


def figure_json(figure: go.Figure) -> str:
    """The figure as JSON text that is safe inside <script type="application/json">."""
    return script_safe(figure.to_json(validate=False))


def script_safe(text: str) -> str:
    """JSON text with <, > and & escaped, so it cannot end a <script> element."""
    return text.translate(_ESCAPES)


def step_response(scenario: dict, config: dict | None, *, y_unit: str | None = None) -> go.Figure:
    """Fig. 8 of one scenario (downsampled trajectories), x in minutes since the step; y in
    ``y_unit`` (None: the model names no unit, the axis shows none)."""
    t_step = None
    if config:
        t_step = (config.get("simulation") or {}).get("initialization_time")
    return plots.step_response_figure(scenario, t_step=t_step, y_unit=y_unit or "")


def eta_over_parameters(scenarios: list[dict]) -> go.Figure:
    """Fig. 9a: eta over the optimal Kp, Ti, Td."""
    return plots.eta_over_parameters_figure(scenarios)


def eta_over_scenarios(
    scenarios: list[dict], parameter_names: list[str], *, axis_titles: dict | None = None
) -> go.Figure:
    """Fig. 9b: eta over the scenario parameters (axis titles: name -> readable title)."""
    return plots.eta_over_scenarios_figure(scenarios, parameter_names, axis_titles=axis_titles)


def comparison(
    a_label: str, b_label: str, pairs: list[tuple[int, float | None, float | None]]
) -> go.Figure:
    """eta per scenario of two assessments side by side (index, eta A, eta B)."""
    figure = go.Figure()
    xs = [p[0] for p in pairs]
    figure.add_trace(
        go.Bar(x=xs, y=[p[1] for p in pairs], name=a_label, marker={"color": plots.TESTED_COLOUR})
    )
    figure.add_trace(
        go.Bar(x=xs, y=[p[2] for p in pairs], name=b_label, marker={"color": plots.OPTIMAL_COLOUR})
    )
    figure.update_layout(
        barmode="group",
        template="plotly_white",
        title={"text": "η per scenario"},
        xaxis={"title": {"text": "scenario"}},
        yaxis={"title": {"text": "η = KPI optimal / KPI tested"}},
        legend={"orientation": "h", "y": -0.2},
        margin={"l": 60, "r": 20, "t": 50, "b": 40},
    )
    return figure
