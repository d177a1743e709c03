"""Outputs of a calibration: results.json, fit.csv and an offline page (calibration.html,
plotly with its script inlined): measured against simulated, and the screening's ranking of
the tuners as a table and a bar chart."""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from assessment.measured import time_axis
from assessment.measured.calibration import simulated_series
from assessment.measured.calibration_config import CalibrationSetup
from assessment.measured.trends import iso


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
    page = calibration_html(setup, simulated, result)
    (out / "calibration.html").write_text(page, encoding="utf-8")


def calibration_html(setup: CalibrationSetup, simulated: dict, result: dict) -> str:
    """The page: the fit's figure, then the screening's table and bar chart (if screened)."""
    parts = [fit_figure(setup, simulated, result).to_html(include_plotlyjs=True, full_html=False)]
    rows = result.get("screening")
    if rows:
        parts.append(screening_table(rows))
        figure = screening_figure(rows)
        parts.append(figure.to_html(include_plotlyjs=False, full_html=False))
    title = html.escape(f"{result['name']}: calibration")
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{title}</title>'
        "<style>body{font-family:sans-serif;margin:1em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}"
        "td:first-child,td:nth-child(2){text-align:left}</style></head><body>\n"
        + "\n".join(parts)
        + "\n</body></html>\n"
    )


def _number(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def screening_table(rows: list[dict]) -> str:
    """The ranking per stage: rank, tuner, mu*, sigma, mu* relative to the stage's largest."""
    first = rows[0]
    cost = ", ".join(
        f"{html.escape(stage)}: {n} simulations"
        for stage, n in dict((r["stage"], r["simulations"]) for r in rows).items()
    )
    body = "".join(
        f"<tr><td>{html.escape(r['stage'])}</td><td>{r['rank']}. {html.escape(r['name'])}</td>"
        f"<td>{_number(r['mu_star'])}</td><td>{_number(r['sigma'])}</td>"
        f"<td>{_share(r['relative'])}</td></tr>"
        for r in rows
    )
    return (
        f"<h2>Screening of the tuners ({html.escape(_method(first['method']))})</h2>"
        "<p>mu*: the mean size of a tuner's elementary effect, the change of the goals in NRMSE "
        "(normalised by the range of the measured values) per range of its bounds (at the start "
        "values for the local effects); sigma: the spread of the effect (interactions, "
        f"nonlinearity; Morris only). {cost}.</p>"
        "<table><thead><tr><th>stage</th><th>tuner</th><th>mu*</th><th>sigma</th>"
        f"<th>of the largest</th></tr></thead><tbody>{body}</tbody></table>"
    )


def _share(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.3g} %"


def _method(method: str) -> str:
    names = {
        "jacobian": "local effects from the fit's first Jacobian",
        "morris": "Morris elementary effects",
        "one_at_a_time": "one at a time",
    }
    return names.get(method, method)


def screening_figure(rows: list[dict]) -> go.Figure:
    """mu* (and sigma, if the method gives one) per tuner as bars, by stage."""
    labels = [f"{r['stage']}: {r['name']}" for r in rows]
    fig = go.Figure(go.Bar(x=labels, y=[r["mu_star"] for r in rows], name="mu*"))
    if any(r["sigma"] is not None for r in rows):
        fig.add_trace(go.Bar(x=labels, y=[r["sigma"] for r in rows], name="sigma"))
    fig.update_layout(
        title=f"Screening ({_method(rows[0]['method'])}): the tuners ranked by mu*",
        yaxis_title="NRMSE per range of the tuner (1)",
        xaxis_title="stage: tuner",
        barmode="group",
        height=380,
        template="plotly_white",
    )
    return fig


def _unit_of(setup: CalibrationSetup, variable: str) -> str:
    """The unit of an FMU variable as its model description declares it ("" if none)."""
    v = setup.info.variable(variable)
    return (getattr(v, "unit", None) or "") if v is not None else ""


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


def fit_figure(setup: CalibrationSetup, simulated: dict, result: dict, zone: str | None = None):
    """One panel per goal: measured and simulated over the whole trend (gaps and warm-ups
    left blank), the calibration classes and the validation interval shaded; labelled in
    the local time of ``zone`` (an IANA name; default the trend's time zone), drawn in UTC so
    that the hour repeated when daylight saving time ends comes once, in order
    (``time_axis``); the axes titled with units."""
    s = setup.series
    zone_name = zone or (setup.data.get("trend") or {}).get("timezone") or "UTC"
    local = ZoneInfo(zone_name)
    times = [time_axis.utc(t) for t in s.t]
    hover = time_axis.hover(s.t, local)
    template = "%{customdata}<br>%{y:.6g}"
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
            go.Scatter(
                x=times,
                y=s.values[g.measured],
                name=f"measured {g.name}",
                mode="lines",
                customdata=hover,
                hovertemplate=template,
            ),
            row=row,
            col=1,
        )
        fig.add_trace(
            go.Scatter(
                x=times,
                y=simulated[g.simulated],
                name=f"simulated {g.name}",
                mode="lines",
                customdata=hover,
                hovertemplate=template,
            ),
            row=row,
            col=1,
        )
        unit = unit or _unit_of(setup, g.simulated)
        fig.update_yaxes(title_text=f"{g.measured} ({unit})" if unit else g.measured, row=row)
    for c in setup.classes:
        fig.add_vrect(
            x0=time_axis.utc(c.start),
            x1=time_axis.utc(c.stop),
            fillcolor="green",
            opacity=0.06,
            line_width=0,
        )
    if setup.validation:
        a, b = setup.validation
        fig.add_vrect(
            x0=time_axis.utc(a), x1=time_axis.utc(b), fillcolor="orange", opacity=0.08, line_width=0
        )
    fig.update_xaxes(**time_axis.axis(s.t, local))
    fig.update_xaxes(title_text=f"local time ({zone_name})", row=len(goals), col=1)
    fig.update_layout(
        title=f"{result['name']}: measured against simulated (green: calibration, orange: "
        "validation)",
        height=280 * len(goals) + 120,
        template="plotly_white",
    )
    return fig
