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

#: The loop's points and the step rule, with their defaults; steps: the times marked by the
#: user (h from the trend's first sample, comma separated), empty to find them.
DEFAULT_LOOP = {"r": None, "y": None, "u": None, "window": 1800.0, "min_size": 0.5, "steps": ""}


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
    loop["steps"] = marked_hours(loop["steps"])
    return loop


def marked_hours(raw) -> list[float] | None:
    """The step times marked by the user: hours from the trend's first sample, increasing, as
    text (comma separated) or a list; None when none are marked. ValueError naming the field."""
    if raw is None or (isinstance(raw, str) and not raw.strip()):
        return None
    cells = raw.split(",") if isinstance(raw, str) else list(raw)
    hours = []
    for cell in cells:
        try:
            value = float(str(cell).strip())
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or value < 0:
            raise ValueError(
                f"steps: '{str(cell).strip()}' is not a time in h from the trend's first sample"
            )
        hours.append(value)
    if any(b <= a for a, b in zip(hours, hours[1:], strict=False)):
        raise ValueError("steps: the marked times must increase")
    return hours


def marked_times(series: Series, hours: list[float]) -> list[float]:
    """The marked hours as s since the epoch; ValueError naming the field for a time after the
    trend's last sample."""
    times = [float(series.t[0]) + 3600.0 * h for h in hours]
    for h, t in zip(hours, times, strict=True):
        if t > series.t[-1]:
            span = (series.t[-1] - series.t[0]) / 3600.0
            raise ValueError(f"steps: {h:g} h is after the trend's last sample ({span:.3g} h)")
    return times


def measured_steps(trend: Trend, loop: dict) -> tuple[Series, list[dict]]:
    """The resampled trend and every step of ``loop`` in it with its KPIs."""
    series = mapped_series(trend)
    marked = loop.get("steps")
    steps = assess_steps(
        series,
        r=loop["r"],
        y=loop["y"],
        u=loop["u"],
        window=loop["window"],
        min_size=loop["min_size"],
        steps=None if marked is None else marked_times(series, marked),
    )
    return series, steps


def step_at(found: list[dict], raw) -> dict:
    """The step numbered ``raw`` (0 is the first) of ``found``; ValueError naming the field."""
    try:
        n = int(str(raw))
    except ValueError:
        raise ValueError(f"step: '{raw}' is not a step number") from None
    if not 0 <= n < len(found):
        raise ValueError(f"step: there is no step {n} (the trend has {len(found)} step(s))")
    if found[n]["status"] != "ok":
        raise ValueError(f"step: step {n} cannot be replayed: {found[n]['reason']}")
    return found[n]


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
    title = f"step at {step['time']}: {step['r_before']:g} -> {step['r_after']:g}"
    return step_layout(figure, title)


def step_layout(figure: go.Figure, title: str) -> go.Figure:
    """The layout of a step's two rows (y above, u below) over minutes since the step."""
    figure.update_layout(
        template="plotly_white",
        title={"text": title},
        legend={"orientation": "h", "y": -0.15},
        margin={"l": 60, "r": 20, "t": 50, "b": 40},
    )
    figure.update_xaxes(title_text="min since the step", row=2, col=1)
    return figure
