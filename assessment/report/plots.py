"""Plotly figures of an assessment, one source for report.html (``assessment.report.html``), the
results page and the facility manager's report of the web app.

The inputs are the JSON dicts of results.json (a scenario result, the whole results), so the
command line report and the web pages draw the same figures (``assessment.report.run_figures``
gives them with a run's titles, axis titles and units). Time
series are downsampled for drawing (min and max per bucket, so peaks stay visible) and sent
as float32 (7 significant digits, more than a figure shows); the stored data is untouched.
Every trace is one plotly.js draws without WebGL or with the one 3-D scatter: the partial
bundle (tools/plotly-bundle) holds scatter, bar and scatter3d only.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import plotly.graph_objects as go
from plotly.colors import sequential

from assessment.advice import outcome
from assessment.report import labels

TESTED_COLOUR = "#c0392b"
OPTIMAL_COLOUR = "#2471a3"
SUGGESTED_COLOUR = "#1e8449"
SETPOINT_COLOUR = "#555555"
FAILED_COLOUR = "#aaaaaa"
INFEASIBLE_COLOUR = "#7f8c8d"
EXCLUDED_COLOURS = {outcome.INFEASIBLE: INFEASIBLE_COLOUR, outcome.FAILED: FAILED_COLOUR}
ETA_SCALE = "Viridis"

#: plotly.js's config for every figure (pages, report page, report.html): no logo, no "send to
#: Chart Studio" button (it offers to upload the chart), and a mode bar of two buttons (save as
#: PNG, reset the view) instead of a dozen tab stops per figure.
PLOTLY_CONFIG = {
    "displaylogo": False,
    "showSendToCloud": False,
    "responsive": True,
    "modeBarButtons": [["toImage", "resetViews"]],
}

# A view from a little further out than plotly's default, so that the axis titles of a 3-D
# scatter stay inside a figure of report height.
_CAMERA = {"eye": {"x": 1.75, "y": 1.75, "z": 1.05}}
_HEIGHT_3D = 600

KPI_LABELS = {"iae": "IAE", "itae": "ITAE", "ise": "ISE", "itse": "ITSE"}


# -- helpers -------------------------------------------------------------------------------------


def downsample(
    t: Sequence[float], *series: Sequence[float], max_points: int = 600
) -> tuple[np.ndarray, ...]:
    """(t, *series) cut to at most ``max_points`` samples for drawing, keeping the peaks.

    t: shape (n,); each series: shape (n,). The samples are split into equal buckets; in each,
    the samples where any series has its minimum or its maximum are kept (so a spike of one
    sample survives), plus the first and the last sample. Series shorter than max_points come
    back unchanged (as arrays). Returns the kept t and each series at the same samples.
    """
    t = np.asarray(t, dtype=float)
    arrays = [np.asarray(s, dtype=float) for s in series]
    n = t.size
    if any(a.shape != t.shape for a in arrays):
        raise ValueError("t and every series must have one shape")
    if n <= max_points:
        return (t, *arrays)
    per_bucket = 2 * max(1, len(arrays))
    buckets = max(1, (max_points - 2) // per_bucket)
    size = math.ceil(n / buckets)
    # Pad the last bucket by repeating the last sample so every bucket has ``size`` samples.
    index = np.minimum(np.arange(buckets * size), n - 1).reshape(buckets, size)
    offsets = index[:, 0]
    keep = [np.array([0, n - 1])]
    for a in arrays or [t]:
        block = a[index]
        keep.append(offsets + np.argmin(block, axis=1))
        keep.append(offsets + np.argmax(block, axis=1))
    chosen = np.unique(np.minimum(np.concatenate(keep), n - 1))
    return (t[chosen], *(a[chosen] for a in arrays))


def _number(value: Any) -> float | None:
    if value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(number) else number


def _usable(scenario: dict) -> bool:
    """The scenario counts in η (see ``assessment.advice.outcome``) and has one."""
    return outcome.of(scenario).counted and _number(scenario.get("eta")) is not None


def _eta_colours(etas: list[float]) -> dict:
    finite = [e for e in etas if math.isfinite(e)]
    return {
        "cmax": max(1.0, max(finite, default=1.0)),
        "cmin": 0.0,
        "color": [min(e, 10.0) for e in etas],
        "colorbar": {"title": {"text": "η"}},
        "colorscale": _colorscale(ETA_SCALE),
        "size": 6,
    }


def _camera() -> dict:
    return {"eye": dict(_CAMERA["eye"])}


def _trajectory(part: dict | None) -> dict | None:
    if not part:
        return None
    trajectory = part.get("trajectory")
    if not trajectory or not trajectory.get("t"):
        return None
    return trajectory


# -- figures -------------------------------------------------------------------------------------
#
# Each figure is built as plotly's JSON (dicts and lists, numpy arrays for the long series), in
# the form plotly's validation gives it: the report serialises that directly, which saves the
# validation of every property (most of the report's time), and the ``*_figure`` functions wrap
# the same JSON in a ``go.Figure`` for the web pages.

#: make_subplots(rows=2, shared_xaxes=True, vertical_spacing=0.08, row_heights=[0.62, 0.38]):
#: the two rows' y domains, computed as plotly computes them.
_ROW_GAP = 0.08
_ROW_HEIGHTS = ((1.0 - _ROW_GAP) * 0.62, (1.0 - _ROW_GAP) * 0.38)
_TOP_DOMAIN = [_ROW_HEIGHTS[1] + _ROW_GAP, 1.0]
_BOTTOM_DOMAIN = [0.0, _ROW_HEIGHTS[1]]


def _figure(spec: dict) -> go.Figure:
    return go.Figure(spec)


def _colorscale(name: str) -> list[list]:
    """A named plotly colorscale as the [position, colour] pairs its validator makes of it."""
    colours = getattr(sequential, name)
    last = len(colours) - 1
    return [[i / last, c] for i, c in enumerate(colours)]


# -- single figures ------------------------------------------------------------------------------


def step_response_figure(scenario: dict, **options: Any) -> go.Figure:
    """The step response of one scenario, tested against optimal (the paper's Fig. 8); the
    options are :func:`step_response_spec`'s."""
    return _figure(step_response_spec(scenario, **options))


def step_response_spec(
    scenario: dict,
    *,
    title: str | None = None,
    t_step: float | None = None,
    y_unit: str = "K",
    max_points: int = 600,
) -> dict:
    """The step response of one scenario as plotly JSON ({"data", "layout"}, not validated).

    Top: setpoint r, y of the tested run, of the optimal reference and of the recommended
    suggestion (where the summary kept its run); bottom: u of each (%).
    x: minutes since the step at ``t_step`` (s; None = the first sample of the tested run).
    A scenario without a reference trajectory shows the tested run alone.
    """
    tested = _trajectory(scenario.get("tested"))
    reference = _trajectory(scenario.get("reference"))
    origin = t_step
    if origin is None:
        source = tested or reference
        origin = float(source["t"][0]) if source else 0.0
    before = _steady_state(scenario, tested or reference)
    data: list[dict] = []
    for trajectory, label, colour in _runs(scenario, tested, reference):
        t, y, r, u = downsample(
            trajectory["t"],
            trajectory["y"],
            trajectory["r"],
            trajectory["u"],
            max_points=max_points,
        )
        if before is not None:
            t, y, r, u = _with_steady_state(before, t, y, r, u)
        minutes, y, r, u = (
            a.astype(np.float32) for a in ((t - origin) / 60.0, y, r, u)
        )  # drawn, not computed with: 7 digits are more than a figure shows
        if not data:
            data.append(_setpoint_trace(minutes, r))
        data += _run_traces(minutes, y, u, label, colour)
    o = outcome.of(scenario)
    layout = _step_layout(_step_title(scenario, o) if title is None else title, y_unit)
    if before is not None and data:
        layout["shapes"] = [_before_step_shade(before, origin)]
        layout["annotations"] = [_before_step_note(before, origin)]
    if o.status == outcome.INFEASIBLE:
        layout["title"]["text"] += f"<br><sub>{_wrap(o.reason, 110)}</sub>"
        layout["margin"]["t"] = 90
    return {"data": data, "layout": layout}


def _runs(scenario: dict, tested: dict | None, reference: dict | None) -> list[tuple]:
    """(trajectory, label, colour) of the tested run, the optimal reference and the recommended
    suggestion's run (kept by the summary), where each has a trajectory."""
    runs = [(tested, "tested controller", TESTED_COLOUR)]
    ref = scenario.get("reference") or {}
    if reference is not None:
        label = "optimal reference PID"
        if ref.get("kp") is not None:
            label += (
                f" (Kp {_fmt(ref.get('kp'))}, Ti {_fmt(ref.get('ti'))}, Td {_fmt(ref.get('td'))})"
            )
        runs.append((reference, label, OPTIMAL_COLOUR))
    suggested = scenario.get("suggested") or {}
    if suggested.get("trajectory"):
        label = (
            f"suggested PID (Kp {_fmt(suggested.get('kp'))}, Ti {_fmt(suggested.get('ti'))}, "
            f"Td {_fmt(suggested.get('td'))})"
        )
        runs.append((_trajectory(suggested), label, SUGGESTED_COLOUR))
    return [run for run in runs if run[0] is not None]


def _setpoint_trace(minutes: np.ndarray, r: np.ndarray) -> dict:
    return {
        "legendgroup": "r",
        "line": {"color": SETPOINT_COLOUR, "dash": "dash", "shape": "hv"},
        "name": "setpoint r",
        "x": minutes,
        "y": r,
        "type": "scatter",
        "xaxis": "x",
        "yaxis": "y",
    }


def _run_traces(minutes: np.ndarray, y: np.ndarray, u: np.ndarray, label: str, colour: str):
    """y of a run in the top row, its u (one legend entry for both) in the bottom row."""
    return [
        {
            "legendgroup": label,
            "line": {"color": colour},
            "name": f"y, {label}",
            "x": minutes,
            "y": y,
            "type": "scatter",
            "xaxis": "x",
            "yaxis": "y",
        },
        {
            "legendgroup": label,
            "line": {"color": colour, "shape": "hv"},
            "name": f"u, {label}",
            "showlegend": False,
            "x": minutes,
            "y": u,
            "type": "scatter",
            "xaxis": "x2",
            "yaxis": "y2",
        },
    ]


def _step_title(scenario: dict, o: outcome.Outcome) -> str:
    title = f"Step response, scenario {scenario.get('index', '')}"
    eta = _number(scenario.get("eta"))
    if o.status == outcome.INFEASIBLE:
        title += " (infeasible: no η)"
    elif eta is not None:
        title += f" (η = {_fmt(eta)})"
    return title


def _step_layout(title: str, y_unit: str) -> dict:
    """Two rows sharing the time axis: y and r on top, u below."""
    return {
        "xaxis": {"anchor": "y", "domain": [0.0, 1.0], "matches": "x2", "showticklabels": False},
        "yaxis": {
            "anchor": "x",
            "domain": list(_TOP_DOMAIN),
            "title": {"text": f"y, r ({y_unit})" if y_unit else "y, r"},
        },
        "xaxis2": {
            "anchor": "y2",
            "domain": [0.0, 1.0],
            "title": {"text": "time since the step (min)"},
        },
        "yaxis2": {"anchor": "x2", "domain": list(_BOTTOM_DOMAIN), "title": {"text": "u (%)"}},
        "title": {"text": html.escape(title)},
        "template": "plotly_white",
        "legend": {"orientation": "h", "y": -0.15},
        "margin": {"l": 60, "r": 20, "t": 60, "b": 40},
    }


def _before_step_note(before: dict, origin: float) -> dict:
    return {
        "text": "steady state before the step",
        "x": (before["t"] - origin) / 60.0,
        "xanchor": "left",
        "xref": "x",
        # In the gap between the two rows, where no curve runs.
        "y": _BOTTOM_DOMAIN[1] + _ROW_GAP / 2,
        "yanchor": "middle",
        "yref": "paper",
        "showarrow": False,
        "font": {"size": 10, "color": SETPOINT_COLOUR},
    }


#: The part before the step that the step response shows, as a fraction of the window.
PRE_STEP_FRACTION = 0.15


def _steady_state(scenario: dict, trajectory: dict | None) -> dict | None:
    """Where the scenario starts: {"t0": first time (s), "t": start of the drawn steady part,
    "y", "u", "r": the setpoint before the step} from its ``start``, or None without one."""
    start = scenario.get("start") or {}
    if trajectory is None or _number(start.get("y")) is None or _number(start.get("u")) is None:
        return None
    t = trajectory["t"]
    t0, span = float(t[0]), float(t[-1]) - float(t[0])
    r = _number(start.get("r"))
    return {
        "t0": t0,
        "t": t0 - PRE_STEP_FRACTION * span,
        "y": float(start["y"]),
        "u": float(start["u"]),
        "r": float(trajectory["r"][0]) if r is None else r,
    }


def _with_steady_state(before: dict, t, y, r, u) -> tuple[np.ndarray, ...]:
    """The series with the steady state before the step in front: constant from
    ``before["t"]`` to the first sample (the setpoint at its value before the step)."""
    t0 = float(t[0])
    return (
        np.concatenate([[before["t"], t0], t]),
        np.concatenate([[before["y"], before["y"]], y]),
        np.concatenate([[before["r"], before["r"]], r]),
        np.concatenate([[before["u"], before["u"]], u]),
    )


def _before_step_shade(before: dict, origin: float) -> dict:
    return {
        "type": "rect",
        "xref": "x",
        "yref": "paper",
        "x0": (before["t"] - origin) / 60.0,
        "x1": (before["t0"] - origin) / 60.0,
        "y0": 0.0,
        "y1": 1.0,
        "fillcolor": "#f0f0f0",
        "line": {"width": 0},
        "layer": "below",
    }


def eta_over_parameters_figure(scenarios: list[dict]) -> go.Figure:
    """η of each scenario over its optimal Kp, Ti, Td (3-D scatter, the paper's Fig. 9a).

    Kp and Ti on log axes (the optimiser searches them on a log scale). Failed scenarios and
    scenarios without a reference are skipped.
    """
    return _figure(eta_over_parameters_spec(scenarios))


def eta_over_parameters_spec(scenarios: list[dict], *, kp_unit: str = "%/K") -> dict:
    """:func:`eta_over_parameters_figure` as plotly JSON ({"data", "layout"}), not validated;
    kp_unit: the unit of Kp on its axis ([u]/[y]).

    Scenarios without η that have an optimum (infeasible ones) are grey points outside the
    colour scale."""

    def placed(s: dict) -> bool:
        ref = s.get("reference") or {}
        return all(_number(ref.get(k)) is not None for k in ("kp", "ti", "td"))

    def coords(rows: list[dict]) -> dict:
        return {
            axis: [s["reference"][k] for s in rows]
            for axis, k in zip("xyz", ("kp", "ti", "td"), strict=True)
        }

    rows = [s for s in scenarios if _usable(s) and placed(s)]
    etas = [_number(s["eta"]) for s in rows]
    hover = f"<br>Kp %{{x:.3g}} {kp_unit}<br>Ti %{{y:.3g}} s<br>Td %{{z:.3g}} s<extra></extra>"
    points = {
        "hovertemplate": "%{text}" + hover,
        "marker": _eta_colours(etas),
        "mode": "markers",
        "name": "scenarios",
        "text": [
            f"scenario {s.get('index')}<br>η = {_fmt(e)}" for s, e in zip(rows, etas, strict=True)
        ],
        **coords(rows),
        "type": "scatter3d",
    }
    data = [points]
    for status, excluded in _excluded([s for s in scenarios if placed(s)]):
        trace = _excluded_trace(status, excluded, scene=True)
        data.append({**trace, "hovertemplate": "%{text}" + hover, **coords(excluded)})
    every = [s for s in scenarios if placed(s)]
    layout = {
        "title": {"text": "η over the optimal PID parameters"},
        "template": "plotly_white",
        "scene": {
            "xaxis": {
                "title": {"text": f"Kp ({kp_unit})"},
                "type": "log",
                **_log_ticks([s["reference"]["kp"] for s in every]),
            },
            "yaxis": {
                "title": {"text": "Ti (s)"},
                "type": "log",
                **_log_ticks([s["reference"]["ti"] for s in every]),
            },
            "zaxis": {"title": {"text": "Td (s)"}},
            "camera": _camera(),
        },
        "legend": {"x": 0.0, "y": 1.0, "xanchor": "left", "bgcolor": "rgba(255,255,255,0.7)"},
        "margin": {"l": 0, "r": 0, "t": 50, "b": 0},
        "height": _HEIGHT_3D,
    }
    return {"data": data, "layout": layout}


def _log_ticks(values: Sequence[float], *, max_ticks: int = 6) -> dict:
    """tickvals/ticktext for a log axis over ``values`` that do not overlap: 1-2-5 steps over
    a narrow range, decades (every second, third ... one when there are many) over a wide one.
    Empty when there is nothing positive to place."""
    positive = [float(v) for v in values if _number(v) is not None and float(v) > 0]
    if not positive:
        return {}
    lo, hi = math.floor(math.log10(min(positive))), math.ceil(math.log10(max(positive)))
    hi = max(hi, lo + 1)
    ticks = [m * 10.0**k for k in range(lo, hi + 1) for m in (1, 2, 5)]
    ticks = [t for t in ticks if min(positive) / 1.5 <= t <= max(positive) * 1.5]
    if len(ticks) > max_ticks:
        decades = [10.0**k for k in range(lo, hi + 1)]
        step = math.ceil(len(decades) / max_ticks)
        ticks = decades[::step]
    return {"tickvals": ticks, "ticktext": [_fmt(t) for t in ticks]}


def eta_over_scenarios_figure(
    scenarios: list[dict], parameter_names: list[str], **options: Any
) -> go.Figure:
    """η over the scenario parameters (the paper's Fig. 9b).

    Three parameters: 3-D scatter coloured by η; two: 2-D scatter coloured by η; one: η over
    the parameter; none: η over the scenario number; more than three: a scatter matrix
    coloured by η. Failed scenarios appear as grey crosses where they can be placed.
    """
    return _figure(eta_over_scenarios_spec(scenarios, parameter_names, **options))


def eta_over_scenarios_spec(
    scenarios: list[dict],
    parameter_names: list[str],
    *,
    axis_titles: Mapping[str, str] | None = None,
) -> dict:
    """:func:`eta_over_scenarios_figure` as plotly JSON ({"data", "layout"}), not validated.
    ``axis_titles``: parameter name -> axis title (default: the readable name of
    ``assessment.report.labels``, without units)."""
    names = list(parameter_names)
    titles = {n: labels.parameter_label(n) for n in names} | dict(axis_titles or {})
    ok = [s for s in scenarios if _usable(s)]
    etas = [_number(s["eta"]) for s in ok]
    text = [f"scenario {s.get('index')}<br>η = {_fmt(e)}" for s, e in zip(ok, etas, strict=True)]
    layout: dict[str, Any] = {
        "template": "plotly_white",
        "title": {"text": "η over the scenario parameters"},
        # Top left, clear of the colour bar on the right.
        "legend": {"x": 0.0, "y": 1.0, "xanchor": "left", "bgcolor": "rgba(255,255,255,0.7)"},
    }
    if 2 <= len(names) <= 3:
        data, axes = _eta_scatter(scenarios, ok, names, titles, etas, text)
    elif len(names) <= 1:
        data, axes = _eta_line(ok, names, titles, etas, text)
    else:
        data, axes = _eta_matrix(ok, names, titles, etas, text)
    layout.update(axes)
    return {"data": data, "layout": layout}


def _column(rows: list[dict], name: str) -> list[float | None]:
    """A scenario parameter's values over ``rows``."""
    return [_number((s.get("parameters") or {}).get(name)) for s in rows]


def _eta_scatter(
    scenarios: list[dict],
    ok: list[dict],
    names: list[str],
    titles: Mapping[str, str],
    etas: list,
    text: list[str],
) -> tuple[list[dict], dict]:
    """Two or three parameters: a 2-D or 3-D scatter coloured by η, the scenarios left out of
    η beside it; the traces and the layout's axes."""
    scene = len(names) == 3
    axes = ("x", "y", "z")[: len(names)]
    data = [
        {
            "hovertemplate": "%{text}<extra></extra>",
            "marker": _eta_colours(etas) if scene else {**_eta_colours(etas), "size": 9},
            "mode": "markers",
            "name": "scenarios",
            "text": text,
            **{axis: _column(ok, name) for axis, name in zip(axes, names, strict=True)},
            "type": "scatter3d" if scene else "scatter",
        }
    ]
    for status, rows in _excluded(scenarios):
        data.append(
            {
                **_excluded_trace(status, rows, scene=scene),
                **{axis: _column(rows, name) for axis, name in zip(axes, names, strict=True)},
            }
        )
    if not scene:
        return data, {
            "xaxis": {"title": {"text": titles[names[0]]}},
            "yaxis": {"title": {"text": titles[names[1]]}},
        }
    layout = {
        "scene": {
            f"{axis}axis": {"title": {"text": titles[name]}}
            for axis, name in zip(axes, names, strict=True)
        }
    }
    layout["scene"]["camera"] = _camera()
    layout["margin"] = {"l": 0, "r": 0, "t": 50, "b": 0}
    layout["height"] = _HEIGHT_3D
    return data, layout


def _eta_line(
    ok: list[dict], names: list[str], titles: Mapping[str, str], etas: list, text: list[str]
) -> tuple[list[dict], dict]:
    """One parameter: η over it; none: η over the scenario number."""
    data = [
        {
            "hovertemplate": "%{text}<extra></extra>",
            "marker": {**_eta_colours(etas), "size": 9},
            "mode": "markers",
            "name": "scenarios",
            "text": text,
            "x": _column(ok, names[0]) if names else [s.get("index") for s in ok],
            "y": etas,
            "type": "scatter",
        }
    ]
    return data, {
        "xaxis": {"title": {"text": titles[names[0]] if names else "scenario"}},
        "yaxis": {"title": {"text": "η"}},
    }


def _eta_matrix(
    ok: list[dict], names: list[str], titles: Mapping[str, str], etas: list, text: list[str]
) -> tuple[list[dict], dict]:
    """More than three parameters: a scatter matrix coloured by η, each pair of parameters
    once (the lower triangle), in plain 2-D scatters (no WebGL: it prints, and the bundle
    needs no splom)."""
    m = len(names) - 1
    gap = 0.25 / m
    data: list[dict] = []
    layout: dict[str, Any] = {"height": 220 * min(m, 4) + 80, "margin": {"t": 50}}
    for row in range(m):
        for col in range(row + 1):
            k = row * m + col + 1
            x, y = ("x", "y") if k == 1 else (f"x{k}", f"y{k}")
            marker = {**_eta_colours(etas), "size": 6, "showscale": k == 1}
            data.append(
                {
                    "hovertemplate": "%{text}<extra></extra>",
                    "marker": marker,
                    "mode": "markers",
                    "name": "scenarios",
                    "legendgroup": "scenarios",
                    "showlegend": k == 1,
                    "text": text,
                    "x": _column(ok, names[col]),
                    "y": _column(ok, names[row + 1]),
                    "type": "scatter",
                    "xaxis": x,
                    "yaxis": y,
                }
            )
            x_axis: dict[str, Any] = {
                "anchor": y,
                "domain": [col / m + gap / 2, (col + 1) / m - gap / 2],
            }
            y_axis: dict[str, Any] = {
                "anchor": x,
                "domain": [1 - (row + 1) / m + gap / 2, 1 - row / m - gap / 2],
            }
            if row == m - 1:
                x_axis["title"] = {"text": titles[names[col]]}
            if col == 0:
                y_axis["title"] = {"text": titles[names[row + 1]]}
            layout["xaxis" if k == 1 else f"xaxis{k}"] = x_axis
            layout["yaxis" if k == 1 else f"yaxis{k}"] = y_axis
    return data, layout


def _excluded(scenarios: list[dict]) -> list[tuple[str, list[dict]]]:
    """The scenarios left out of η, grouped by status (infeasible, failed), in that order."""
    groups: dict[str, list[dict]] = {outcome.INFEASIBLE: [], outcome.FAILED: []}
    for s in scenarios:
        if not _usable(s):
            status = outcome.of(s).status
            groups[status if status in groups else outcome.FAILED].append(s)
    return [(status, rows) for status, rows in groups.items() if rows]


def _excluded_trace(status: str, rows: list[dict], *, scene: bool) -> dict:
    """Grey markers of scenarios without η: no colour scale, a legend entry of their own, the
    reason in the hover text."""
    size = 4 if scene else 9
    marker: dict[str, Any] = {"color": EXCLUDED_COLOURS[status], "size": size, "opacity": 0.7}
    if not scene:  # 3-D markers other than circles are font glyphs; a circle always draws
        marker["symbol"] = "circle-open" if status == outcome.INFEASIBLE else "x"
    return {
        "hovertemplate": "%{text}<extra></extra>",
        "marker": marker,
        "mode": "markers",
        "name": f"{status} (no η)",
        "text": [
            f"scenario {s.get('index')}: {_e(status)}<br>{_wrap(outcome.of(s).reason)}"
            for s in rows
        ],
        "type": "scatter3d" if scene else "scatter",
    }


def _wrap(text: str, width: int = 60) -> str:
    """``text`` escaped, broken into lines of about ``width`` characters for a hover label."""
    lines, line = [], ""
    for word in str(text).split():
        if line and len(line) + len(word) > width:
            lines.append(line)
            line = ""
        line = f"{line} {word}".strip()
    return "<br>".join(_e(x) for x in [*lines, line] if x)


def _fmt(value: Any, digits: int = 3) -> str:
    """A number for people as the pages write it (``labels.num``: three significant digits,
    thousands separated); '—' for none, a text escaped."""
    number = _number(value)
    if number is None:
        return "—" if not isinstance(value, str) else html.escape(value)
    if math.isinf(number):
        return "∞" if number > 0 else "−∞"
    return labels.num(number, digits)


def _e(text: Any) -> str:
    return html.escape(str(text))
