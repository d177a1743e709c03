"""The pages' plotly figures: the engine's figure specs (``assessment.report.plots``, which
report.html draws too), serialised for a <script> tag."""

from __future__ import annotations

import plotly.graph_objects as go

from assessment.report import run_figures
from assessment.report.figure_html import figure_text

_ESCAPES = {ord("<"): "\\u003c", ord(">"): "\\u003e", ord("&"): "\\u0026"}


def figure_json(figure: go.Figure) -> str:
    """The figure as JSON text that is safe inside <script type="application/json">."""
    return script_safe(figure.to_json(validate=False))


def spec_json(spec: dict) -> str:
    """A figure spec of ``assessment.report.plots`` as :func:`figure_json` writes a figure."""
    return script_safe(figure_text(spec))


def script_safe(text: str) -> str:
    """JSON text with <, > and & escaped, so it cannot end a <script> element."""
    return text.translate(_ESCAPES)


def step_response(scenario: dict, results: dict, *, variable_units: dict | None = None) -> str:
    """Fig. 8 of one scenario of the run ``results`` (downsampled trajectories), as report.html
    draws it."""
    return spec_json(run_figures.run_step_spec(scenario, results, variable_units=variable_units))


def eta_figures(results: dict, *, variable_units: dict | None = None) -> dict[str, str]:
    """Fig. 9a and 9b of the run ``results`` ("eta_params", "eta_scenarios"), as report.html
    draws them."""
    specs = run_figures.run_eta_specs(results, variable_units=variable_units)
    return {name: spec_json(spec) for name, spec in specs.items()}


def comparison(
    a_label: str, b_label: str, pairs: list[tuple[int, float | None, float | None]]
) -> str:
    """eta per scenario of two assessments side by side (index, eta A, eta B)."""
    return spec_json(run_figures.comparison_spec(a_label, b_label, pairs))
