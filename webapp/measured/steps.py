"""Measured step responses of a trend: found with the engine (``assessment.measured``), with the
same KPIs as a simulation, one figure per step and the before/after comparison of two trends."""

from __future__ import annotations

import math

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from assessment import kpi, plots
from assessment.measured import assess_steps, compare
from assessment.trends import Series
from webapp.measured.models import Trend
from webapp.measured.trendfile import mapped_series, positive

#: The loop's points and the step rule, with their defaults.
DEFAULT_LOOP = {"r": None, "y": None, "u": None, "window": 1800.0, "min_size": 0.5}


def loop_of(trend: Trend, raw: dict) -> dict:
    """The loop to assess (setpoint r, process variable y, controller output u: points of the
    trend; window in s; min_size of a step in r's unit); ValueError naming a bad entry."""
    loop = {**DEFAULT_LOOP, **{k: raw.get(k) for k in DEFAULT_LOOP if raw.get(k) not in (None, "")}}
    points = trend.points()
    for key in ("r", "y", "u"):
        if loop[key] not in points:
            raise ValueError(f"{key}: '{loop[key]}' is not a point of the trend")
    for key in ("window", "min_size"):
        loop[key] = positive(loop, key)
    return loop


def measured_steps(trend: Trend, loop: dict) -> tuple[Series, list[dict]]:
    """The resampled trend and every step of ``loop`` in it with its KPIs."""
    series = mapped_series(trend)
    steps = assess_steps(
        series,
        r=loop["r"],
        y=loop["y"],
        u=loop["u"],
        window=loop["window"],
        min_size=loop["min_size"],
    )
    return series, steps


def before_after(before: list[dict], after: list[dict]) -> list[dict]:
    """Per KPI: mean before, mean after and the improvement (1 - after / before)."""
    table = compare(before, after)
    return [{"name": n, **table[n]} for n in kpi.ALL_NAMES]


def step_figure(series: Series, step: dict, loop: dict) -> go.Figure:
    """One measured step: r and y over minutes since the step above, u below."""
    k = int(np.searchsorted(series.t, step["t_step"] - 1e-6))
    end = k + int(round(step["window"] / series.step)) + 1
    sl = slice(max(k - 1, 0), end)
    minutes = ((series.t[sl] - series.t[k]) / 60.0).tolist()
    figure = make_subplots(rows=2, cols=1, shared_xaxes=True, row_heights=[0.65, 0.35])
    for name, row, colour in (
        (loop["r"], 1, plots.SETPOINT_COLOUR),
        (loop["y"], 1, plots.TESTED_COLOUR),
        (loop["u"], 2, plots.OPTIMAL_COLOUR),
    ):
        values = [v if math.isfinite(v) else None for v in series.values[name][sl].tolist()]
        figure.add_trace(
            go.Scatter(x=minutes, y=values, name=name, mode="lines", line={"color": colour}),
            row=row,
            col=1,
        )
    figure.update_layout(
        template="plotly_white",
        title={"text": f"step at {step['time']}: {step['r_before']:g} -> {step['r_after']:g}"},
        legend={"orientation": "h", "y": -0.15},
        margin={"l": 60, "r": 20, "t": 50, "b": 40},
    )
    figure.update_xaxes(title_text="min since the step", row=2, col=1)
    return figure
