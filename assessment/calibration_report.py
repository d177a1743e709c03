"""Outputs of a calibration: results.json, fit.csv and an offline plot of measured against
simulated (calibration.html, plotly with its script inlined)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from assessment.calibration import simulated_series
from assessment.calibration_config import CalibrationSetup
from assessment.trends import iso


def _clean(value: Any) -> Any:
    """JSON-ready: NaN and infinities become None, numpy scalars floats."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write(out: Path, result: dict, setup: CalibrationSetup) -> None:
    """DIR/results.json, DIR/fit.csv (time, measured and simulated per goal) and
    DIR/calibration.html."""
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_clean(result), indent=2)
    (out / "results.json").write_text(text + "\n", encoding="utf-8")
    values = {name: p["value"] for name, p in result["parameters"].items()}
    simulated = simulated_series(setup, values)
    _write_fit_csv(out / "fit.csv", setup, simulated)
    figure = fit_figure(setup, simulated, result)
    figure.write_html(out / "calibration.html", include_plotlyjs=True, full_html=True)


def _write_fit_csv(path: Path, setup: CalibrationSetup, simulated: dict) -> None:
    s = setup.series
    header = ["time"]
    columns = []
    for g in setup.goals:
        header += [f"measured.{g.name}", f"simulated.{g.name}"]
        columns += [s.values[g.measured], simulated[g.simulated]]
    lines = [",".join(header)]
    for k, t in enumerate(s.t):
        cells = [f"{c[k]:.10g}" if np.isfinite(c[k]) else "" for c in columns]
        lines.append(",".join([iso(float(t)), *cells]))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def fit_figure(setup: CalibrationSetup, simulated: dict, result: dict):
    """One panel per goal: measured and simulated over the whole trend (gaps and warm-ups
    left blank), the calibration classes and the validation interval shaded."""
    s = setup.series
    times = [iso(float(t)) for t in s.t]
    goals = setup.goals
    cal, val = result["nrmse"]["calibration"], result["nrmse"].get("validation") or {}
    titles = [
        f"{g.name}: NRMSE {cal.get(g.name, float('nan')):.4f} calibration"
        + (f", {val[g.name]:.4f} validation" if g.name in val else "")
        for g in goals
    ]
    fig = make_subplots(rows=len(goals), cols=1, shared_xaxes=True, subplot_titles=titles)
    for row, g in enumerate(goals, start=1):
        unit = s.units.get(g.measured) or ""
        fig.add_trace(
            go.Scatter(x=times, y=s.values[g.measured], name=f"measured {g.name}", mode="lines"),
            row=row,
            col=1,
        )
        fig.add_trace(
            go.Scatter(x=times, y=simulated[g.simulated], name=f"simulated {g.name}", mode="lines"),
            row=row,
            col=1,
        )
        fig.update_yaxes(title_text=f"{g.measured} ({unit})" if unit else g.measured, row=row)
    for c in setup.classes:
        fig.add_vrect(
            x0=iso(c.start), x1=iso(c.stop), fillcolor="green", opacity=0.06, line_width=0
        )
    if setup.validation:
        a, b = setup.validation
        fig.add_vrect(x0=iso(a), x1=iso(b), fillcolor="orange", opacity=0.08, line_width=0)
    fig.update_layout(
        title=f"{result['name']}: measured against simulated (green: calibration, orange: "
        "validation)",
        height=280 * len(goals) + 120,
        template="plotly_white",
    )
    return fig
