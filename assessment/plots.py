"""Plotly figures of an assessment and the self-contained HTML report.

The inputs are the JSON dicts of results.json (a scenario result, the whole results), so the
command line report and the web pages draw the same figures. Time series are downsampled for
drawing (min and max per bucket, so peaks stay visible); the stored data is untouched.
"""

from __future__ import annotations

import html
import json
import math
import pkgutil
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from assessment import labels, narrative, outcome
from assessment.analysis import vendor_terms

if TYPE_CHECKING:
    import plotly.graph_objects as go

TESTED_COLOUR = "#c0392b"
OPTIMAL_COLOUR = "#2471a3"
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
    """The scenario counts in η (see ``assessment.outcome``) and has one."""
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
    import plotly.graph_objects as go

    return go.Figure(spec)


def _colorscale(name: str) -> list[list]:
    """A named plotly colorscale as the [position, colour] pairs its validator makes of it."""
    from plotly.colors import sequential

    colours = getattr(sequential, name)
    last = len(colours) - 1
    return [[i / last, c] for i, c in enumerate(colours)]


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

    Top: setpoint r, y of the tested run and y of the optimal reference; bottom: u of both (%).
    x: minutes since the step at ``t_step`` (s; None = the first sample of the tested run).
    A scenario without a reference trajectory shows the tested run alone.
    """
    tested = _trajectory(scenario.get("tested"))
    reference = _trajectory(scenario.get("reference"))
    origin = t_step
    if origin is None:
        source = tested or reference
        origin = float(source["t"][0]) if source else 0.0
    runs = [(tested, "tested controller", TESTED_COLOUR)]
    before = _steady_state(scenario, tested or reference)
    ref = scenario.get("reference") or {}
    if reference is not None:
        label = "optimal reference PID"
        if ref.get("kp") is not None:
            label += (
                f" (Kp {_fmt(ref.get('kp'))}, Ti {_fmt(ref.get('ti'))}, Td {_fmt(ref.get('td'))})"
            )
        runs.append((reference, label, OPTIMAL_COLOUR))
    data: list[dict] = []
    for trajectory, label, colour in runs:
        if trajectory is None:
            continue
        t, y, r, u = downsample(
            trajectory["t"],
            trajectory["y"],
            trajectory["r"],
            trajectory["u"],
            max_points=max_points,
        )
        if before is not None:
            t, y, r, u = _with_steady_state(before, t, y, r, u)
        minutes = (t - origin) / 60.0
        if not data:
            data.append(
                {
                    "legendgroup": "r",
                    "line": {"color": SETPOINT_COLOUR, "dash": "dash", "shape": "hv"},
                    "name": "setpoint r",
                    "x": minutes,
                    "y": r,
                    "type": "scatter",
                    "xaxis": "x",
                    "yaxis": "y",
                }
            )
        data.append(
            {
                "legendgroup": label,
                "line": {"color": colour},
                "name": f"y, {label}",
                "x": minutes,
                "y": y,
                "type": "scatter",
                "xaxis": "x",
                "yaxis": "y",
            }
        )
        data.append(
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
            }
        )
    o = outcome.of(scenario)
    if title is None:
        title = f"Step response, scenario {scenario.get('index', '')}"
        eta = _number(scenario.get("eta"))
        if o.status == outcome.INFEASIBLE:
            title += " (infeasible: no η)"
        elif eta is not None:
            title += f" (η = {_fmt(eta)})"
    layout = {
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
    if before is not None and data:
        layout["shapes"] = [_before_step_shade(before, origin)]
        layout["annotations"] = [
            {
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
        ]
    if o.status == outcome.INFEASIBLE:
        layout["title"]["text"] += f"<br><sub>{_wrap(o.reason, 110)}</sub>"
        layout["margin"]["t"] = 90
    return {"data": data, "layout": layout}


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


def eta_over_parameters_spec(scenarios: list[dict]) -> dict:
    """:func:`eta_over_parameters_figure` as plotly JSON ({"data", "layout"}), not validated.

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
    hover = "<br>Kp %{x:.3g} %/K<br>Ti %{y:.3g} s<br>Td %{z:.3g} s<extra></extra>"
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
                "title": {"text": "Kp (%/K)"},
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
    ``assessment.labels``, without units)."""
    names = list(parameter_names)
    titles = {n: labels.parameter_label(n) for n in names} | dict(axis_titles or {})
    ok = [s for s in scenarios if _usable(s)]
    etas = [_number(s["eta"]) for s in ok]
    text = [f"scenario {s.get('index')}<br>η = {_fmt(e)}" for s, e in zip(ok, etas, strict=True)]

    def column(rows: list[dict], name: str) -> list[float | None]:
        return [_number((s.get("parameters") or {}).get(name)) for s in rows]

    data: list[dict] = []
    layout: dict[str, Any] = {
        "template": "plotly_white",
        "title": {"text": "η over the scenario parameters"},
        # Top left, clear of the colour bar on the right.
        "legend": {"x": 0.0, "y": 1.0, "xanchor": "left", "bgcolor": "rgba(255,255,255,0.7)"},
    }
    scene = len(names) == 3
    if 2 <= len(names) <= 3:
        axes = ("x", "y", "z")[: len(names)]
        data.append(
            {
                "hovertemplate": "%{text}<extra></extra>",
                "marker": _eta_colours(etas) if scene else {**_eta_colours(etas), "size": 9},
                "mode": "markers",
                "name": "scenarios",
                "text": text,
                **{axis: column(ok, name) for axis, name in zip(axes, names, strict=True)},
                "type": "scatter3d" if scene else "scatter",
            }
        )
        for status, rows in _excluded(scenarios):
            data.append(
                {
                    **_excluded_trace(status, rows, scene=scene),
                    **{axis: column(rows, name) for axis, name in zip(axes, names, strict=True)},
                }
            )
        if scene:
            layout["scene"] = {
                f"{axis}axis": {"title": {"text": titles[name]}}
                for axis, name in zip(axes, names, strict=True)
            }
            layout["scene"]["camera"] = _camera()
            layout["margin"] = {"l": 0, "r": 0, "t": 50, "b": 0}
            layout["height"] = _HEIGHT_3D
        else:
            layout["xaxis"] = {"title": {"text": titles[names[0]]}}
            layout["yaxis"] = {"title": {"text": titles[names[1]]}}
    elif len(names) <= 1:
        data.append(
            {
                "hovertemplate": "%{text}<extra></extra>",
                "marker": {**_eta_colours(etas), "size": 9},
                "mode": "markers",
                "name": "scenarios",
                "text": text,
                "x": column(ok, names[0]) if names else [s.get("index") for s in ok],
                "y": etas,
                "type": "scatter",
            }
        )
        layout["xaxis"] = {"title": {"text": titles[names[0]] if names else "scenario"}}
        layout["yaxis"] = {"title": {"text": "η"}}
    else:
        data.append(
            {
                "diagonal": {"visible": False},
                "dimensions": [
                    {"label": titles[name], "values": column(ok, name)} for name in names
                ],
                "marker": _eta_colours(etas),
                "name": "scenarios",
                "text": text,
                "type": "splom",
            }
        )
        layout["height"] = 250 * min(len(names), 4)
    return {"data": data, "layout": layout}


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


# -- report --------------------------------------------------------------------------------------

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif;
       color: #222; max-width: 1100px; margin: 2em auto; padding: 0 1em; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.1em; }
h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
.muted { color: #666; font-size: 0.9em; }
.lead { font-size: 1.1em; background: #f4f6f8; padding: 0.8em 1em; border-left: 4px solid #2471a3; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #d5d8dc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f4f6f8; }
td.l, th.l { text-align: left; }
.figure { margin: 1em 0 2em 0; }
.scroll { overflow-x: auto; }
td.l:first-child { white-space: nowrap; }
.warn { color: #9a5b00; }
.bad { color: #a93226; }
img.print-image { display: none; }
@media print {
  body { margin: 0; max-width: none; font-size: 10.5pt; }
  .figure { break-inside: avoid; page-break-inside: avoid; }
  .print-ready { display: none !important; }
  img.print-image { display: block; width: 100%; height: auto; }
  details > *:not(summary) { display: block; }
}
"""

#: Still pictures of the figures for printing (a WebGL chart prints blank, a live layout is
#: laid out for the screen), made once the page has drawn them.
_PRINT_SCRIPT = """
window.addEventListener("load", function () {
  document.querySelectorAll(".plotly-graph-div").forEach(function (el) {
    var width = 1000, height = Math.round(width * el.clientHeight / Math.max(1, el.clientWidth));
    Plotly.toImage(el, { format: "png", width: width, height: height }).then(function (url) {
      var img = document.createElement("img");
      img.className = "print-image";
      img.alt = "printable picture of the figure above";
      img.src = url;
      el.parentNode.insertBefore(img, el.nextSibling);
      el.classList.add("print-ready");
    });
  });
});
"""


def _fmt(value: Any, digits: int = 4) -> str:
    """A number for people: '—' for none, thousands separators for large values."""
    number = _number(value)
    if number is None:
        return "—" if not isinstance(value, str) else html.escape(value)
    if math.isinf(number):
        return "∞" if number > 0 else "−∞"
    if number == 0:
        return "0"
    if 1e4 <= abs(number) < 1e12:
        return f"{number:,.0f}"
    return f"{number:.{digits}g}"


def _percent(value: Any) -> str:
    return narrative.percent(value)


def _e(text: Any) -> str:
    return html.escape(str(text))


def _table(header: list[str] | None, rows: list[list[str]], *, left: int = 1) -> str:
    """An HTML table (no header row for None); the first ``left`` columns align left.

    Cells are already HTML. Wide tables scroll sideways instead of widening the page.
    """

    def cell(tag: str, i: int, content: str) -> str:
        cls = ' class="l"' if i < left else ""
        return f"<{tag}{cls}>{content}</{tag}>"

    head = ""
    if header is not None:
        head = "<thead><tr>" + "".join(cell("th", i, h) for i, h in enumerate(header))
        head += "</tr></thead>"
    body = "".join(
        "<tr>" + "".join(cell("td", i, c) for i, c in enumerate(row)) + "</tr>" for row in rows
    )
    return f'<div class="scroll"><table>{head}<tbody>{body}</tbody></table></div>'


def _system_text(system: Any) -> str:
    if isinstance(system, str):
        return _e(system)
    if not isinstance(system, dict):
        return "—"
    what = system.get("model") or system.get("fmu") or system.get("type") or "—"
    parts = [f"<b>{_e(what)}</b>"]
    if system.get("y"):
        parts.append(f"process variable y = <code>{_e(system['y'])}</code>")
    if system.get("u"):
        parts.append(f"controller output u → <code>{_e(system['u'])}</code>")
    return ", ".join(parts)


def _controller_text(controller: dict) -> str:
    kind = controller.get("type", "—")
    if kind != "pid":
        return f"{_e(kind)} controller"
    ti = controller.get("ti")
    return (
        f"PID, Kp = {_fmt(controller.get('kp'))} %/K, "
        f"Ti = {_fmt(ti) + ' s' if ti is not None else 'none (no integral action)'}, "
        f"Td = {_fmt(controller.get('td', 0.0))} s, output {_fmt(controller.get('u_min', 0.0))}"
        f"–{_fmt(controller.get('u_max', 100.0))} %, {_e(controller.get('action', 'direct'))} "
        "action"
    )


def _signal_text(spec: dict) -> str:
    if not isinstance(spec, dict):
        return "—"
    items = []
    for key, value in spec.items():
        if key in ("function", "variable"):
            continue
        if isinstance(value, dict) and "min" in value:
            items.append(f"{_e(key)} {_fmt(value['min'])}…{_fmt(value['max'])}")
        else:
            items.append(f"{_e(key)} {_fmt(value)}")
    head = _e(spec.get("function", "?"))
    if spec.get("variable"):
        head = f"<code>{_e(spec['variable'])}</code>: {head}"
    return f"{head} ({', '.join(items)})" if items else head


@lru_cache(maxsize=1)
def _template(name: str = "plotly_white") -> dict:
    """A plotly template as the JSON plotly ships it (what ``go.Figure`` expands a template
    name into), read without building plotly's Template object."""
    return json.loads(pkgutil.get_data("plotly", f"package_data/templates/{name}.json"))


def figure_json(spec: dict) -> dict:
    """The JSON of a figure spec as ``go.Figure(spec).to_dict()`` gives it, without validating:
    the template name expanded, numpy arrays as plotly.js typed arrays (base64)."""
    from _plotly_utils.utils import convert_to_base64

    figure = _copy(spec)  # the conversion replaces arrays in place: leave ``spec`` alone
    template = figure["layout"].pop("template", None)
    if isinstance(template, str):
        template = _copy(_template(template))  # the cached one stays as plotly ships it
    if template is not None:  # plotly puts it first
        figure["layout"] = {"template": template, **figure["layout"]}
    convert_to_base64(figure)
    return figure


def _copy(value: Any) -> Any:
    """``value`` with its dicts and lists copied, the arrays and scalars in them shared."""
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


def _figure_html(spec: dict) -> str:
    """A figure's <div> and script, as ``go.Figure(spec).to_html`` writes it."""
    from plotly.io import to_html

    return to_html(
        figure_json(spec),
        validate=False,
        full_html=False,
        include_plotlyjs=False,
        default_height="520px",
        config=PLOTLY_CONFIG,
    )


def load_report_tools() -> None:
    """Load what :func:`report_html` loads at its first call (plotly's HTML and JSON writers,
    the template, plotly.js: about 0.1 s), so that a caller with an idle core can pay for it
    while it waits."""
    _colorscale(ETA_SCALE)
    _figure_html({"data": [{"x": np.zeros(2)}], "layout": {"template": "plotly_white"}})
    _plotlyjs()


@lru_cache(maxsize=1)
def _plotlyjs() -> str:
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def _scenario_columns(names: Sequence[str], kpi_label: str) -> list[str]:
    """The report's columns for a scenario: index, parameters, index KPI, eta, optimum."""
    return [
        "scenario",
        *map(_e, names),
        f"{kpi_label} tested",
        f"{kpi_label} optimal",
        "η",
        "opt. Kp",
        "opt. Ti",
        "opt. Td",
    ]


def _scenario_cells(s: dict, names: Sequence[str], index_kpi: str) -> list[str]:
    """The cells of :func:`_scenario_columns` for scenario ``s``."""
    tested_kpis = (s.get("tested") or {}).get("kpis") or {}
    ref = s.get("reference") or {}
    params = s.get("parameters") or {}
    return [
        _e(s.get("index")),
        *(_fmt(params.get(n)) for n in names),
        _fmt(tested_kpis.get(index_kpi)),
        _fmt((ref.get("kpis") or {}).get(index_kpi)),
        _fmt(s.get("eta"), 3),
        _fmt(ref.get("kp")),
        _fmt(ref.get("ti")),
        _fmt(ref.get("td")),
    ]


def report_html(results: dict) -> str:
    """A self-contained HTML report of an assessment (plotly.js inlined; opens offline).

    Sections: what was tested, the result in brief (η statistics), the worst cases, the
    suggested parameters (Kp/Ti/Td and vendor terms), the verification, the figures (the first
    worst case's step response, η over the optimal parameters, η over the scenario
    parameters) and every scenario. ``results`` is the dict of results.json; missing parts are
    reported as missing, not as an error.
    """
    config = results.get("config") or {}
    summary = results.get("summary") or {}
    scenarios = list(results.get("scenarios") or [])
    by_index = {s.get("index"): s for s in scenarios}
    names = list(results.get("parameter_names") or [])
    index_kpi = summary.get("kpi") or (config.get("kpi") or {}).get("index", "itae")
    kpi_label = KPI_LABELS.get(index_kpi, str(index_kpi).upper())
    simulation = config.get("simulation") or {}
    doe = config.get("doe") or {}
    controller = config.get("controller") or {}
    title = config.get("name") or "Assessment"
    t_step = _number(simulation.get("initialization_time"))

    parts: list[str] = []
    add = parts.append
    add(f"<h1>Controller assessment: {_e(title)}</h1>")
    meta = [f"Loopcheck {_e(results.get('version', ''))}".strip()]
    if results.get("fmu_sha256"):
        meta.append(f"system model sha256 {_e(str(results['fmu_sha256'])[:12])}…")
    if results.get("seed") is not None:
        meta.append(f"seed {_e(results['seed'])}")
    add(f'<p class="muted">{" · ".join(meta)}</p>')
    if config.get("description"):
        add(f"<p>{_e(config['description'])}</p>")

    # What was tested
    n_total = summary.get("n_scenarios", len(scenarios))
    n_ok = summary.get("n_ok", sum(1 for s in scenarios if s.get("status") == "ok"))
    n_failed = summary.get("n_failed", len(scenarios) - n_ok)
    add("<h2>What was tested</h2>")
    disturbances = doe.get("disturbances") or []
    rows = [
        ["System", _system_text(config.get("system"))],
        ["Controller under test", _controller_text(controller)],
        [
            "Scenarios",
            f"{_e(n_total)} ({_e(doe.get('method', 'lhs'))} sampling, seed "
            f"{_e(doe.get('seed', results.get('seed', '—')))}); {_e(n_ok)} simulated, "
            f"{_e(n_failed)} failed"
            + (
                f", {_e(summary['n_infeasible'])} infeasible (setpoints the plant cannot hold "
                "with its output at the limits: no controller reaches them; left out of η, the "
                "worst cases and the suggestion)"
                if summary.get("n_infeasible")
                else ""
            ),
        ],
        ["Setpoint", _signal_text(doe.get("setpoint"))],
        ["Disturbances", "<br>".join(_signal_text(d) for d in disturbances) or "none"],
        [
            "Simulation",
            f"{_fmt(simulation.get('time'))} s in total, step at {_fmt(t_step)} s "
            f"(after the initialization), communication step {_fmt(simulation.get('step'))} s",
        ],
        [
            "Benchmark",
            f"an optimal PID per scenario minimising the {kpi_label}; "
            f"η = {kpi_label}<sub>opt</sub> / {kpi_label}<sub>tested</sub> "
            "(1 = as good as the optimal PID)",
        ],
    ]
    add(_table(None, rows, left=2))

    # In brief: the same sentences as the web app's report (assessment.narrative)
    stats = summary.get("eta") or {}
    text = narrative.report_text(results)
    add("<h2>Result in brief</h2>")
    add(f'<p id="what">{_e(text["what"])}</p>')
    if text["how_well"]:
        lead = "lead" if _number(stats.get("mean")) is not None else "lead bad"
        add(f'<p class="{lead}" id="how-well">{_e(text["how_well"])}</p>')
    else:
        add('<p class="lead bad">No scenario was assessed successfully.</p>')
    if text["improvement"]:
        add(f'<p id="improvement">{_e(text["improvement"])}</p>')
    for caveat in text["caveats"]:
        add(f'<p class="warn">{_e(caveat)}</p>')
    add(
        _table(
            ["η", "mean", "median", "min", "max"],
            [["value", *(_fmt(stats.get(k), 3) for k in ("mean", "median", "min", "max"))]],
        )
    )

    # Worst cases
    worst = [i for i in summary.get("worst_cases") or [] if i in by_index]
    add("<h2>Worst cases</h2>")
    if worst:
        add(
            f"<p>The scenarios with the lowest η, lowest first ({kpi_label} in units of y·s² "
            "for ITAE, y·s for IAE; times in s).</p>"
        )
        header = [
            *_scenario_columns(names, kpi_label),
            "rise time",
            "settling time",
            "overshoot %",
        ]
        table_rows = []
        for i in worst:
            s = by_index[i]
            tested_kpis = (s.get("tested") or {}).get("kpis") or {}
            table_rows.append(
                [
                    *_scenario_cells(s, names, index_kpi),
                    _fmt(tested_kpis.get("rise_time")),
                    _fmt(tested_kpis.get("settling_time")),
                    _fmt(tested_kpis.get("overshoot"), 3),
                ]
            )
        add(_table(header, table_rows))
        on_bound = sorted(
            {b for i in worst for b in (by_index[i].get("reference") or {}).get("on_bound") or []}
        )
        if on_bound:
            add(
                f'<p class="warn">The optimum sits on a bound of {_e(", ".join(on_bound))} in '
                "some worst cases: the reference bounds may be too tight.</p>"
            )
    else:
        add("<p>None.</p>")

    # Suggestion
    suggestion = summary.get("suggestion") or {}
    add("<h2>Suggested parameters</h2>")
    if suggestion.get("kp") is not None:
        vendor = suggestion.get("vendor") or {}
        ti_now = controller.get("ti")
        rows = [
            ["Kp (%/K)", _fmt(controller.get("kp")), _fmt(suggestion.get("kp"))],
            ["Ti (s)", _fmt(ti_now) if ti_now is not None else "none", _fmt(suggestion.get("ti"))],
            ["Td (s)", _fmt(controller.get("td", 0.0)), _fmt(suggestion.get("td"))],
            ["proportional band Xp (K)", _vendor_now(controller, "xp"), _fmt(vendor.get("xp"))],
            ["reset time Tn (s)", _vendor_now(controller, "tn"), _fmt(vendor.get("tn"))],
            ["derivative time Tv (s)", _vendor_now(controller, "tv"), _fmt(vendor.get("tv"))],
        ]
        head = ["parameter", "now" if controller.get("type") == "pid" else "—", "suggested"]
        add(_table(head, rows))
        cluster = summary.get("cluster") or {}
        if suggestion.get("source") and suggestion["source"] != "cluster centre":
            note = (
                f"Taken from the {_e(suggestion['source'])}, which scored best over all scenarios"
            )
        else:
            note = "The centre of the optimal parameters of the worst cases"
        if cluster.get("members"):
            note += f" (cluster of scenarios {_e(', '.join(str(m) for m in cluster['members']))})"
        note += "."
        if suggestion.get("td_dropped"):
            note += " Td is set to 0: the derivative action changed the KPI too little to matter."
        add(f"<p>{note} Xp = output span / Kp; Tn = Ti; Tv = Td.</p>")
        caveat = narrative.bound_caveat(suggestion, config)
        if caveat:
            add(f'<p class="warn" id="bound-caveat">{_e(caveat)}</p>')
    else:
        add("<p>No suggestion (no successful worst case).</p>")

    if text["next_steps"]:
        add("<h2>What to do next</h2>")
        add("<ol>" + "".join(f"<li>{_e(step)}</li>" for step in text["next_steps"]) + "</ol>")

    # Verification
    verification = summary.get("verification") or {}
    add("<h2>Verification</h2>")
    checks = verification.get("scenarios") or []
    if checks:
        add(
            f"<p>The suggestion was simulated on every scenario. Mean {kpi_label} improvement "
            f"over the tested controller: <b>{_percent(verification.get('mean_improvement'))}</b>"
            f" (median {_percent(verification.get('median_improvement'))}).</p>"
        )
        rows = [
            [
                _e(c.get("index")),
                _fmt(c.get("kpi_tested")),
                _fmt(c.get("kpi_suggested")),
                _percent(c.get("improvement")),
            ]
            for c in checks
        ]
        add("<details><summary>Per scenario</summary>")
        add(
            _table(
                ["scenario", f"{kpi_label} tested", f"{kpi_label} suggested", "improvement"], rows
            )
        )
        add("</details>")
    else:
        add("<p>No verification run.</p>")

    # Figures
    add("<h2>Figures</h2>")
    first = by_index.get(worst[0]) if worst else None
    if first is not None and _trajectory(first.get("tested")) is not None:
        add('<div class="figure">')
        add(
            _figure_html(
                step_response_spec(
                    first,
                    t_step=t_step,
                    title=f"Worst case: scenario {first.get('index')} (η = {_fmt(first.get('eta'), 3)})",
                )
            )
        )
        add("</div>")
    else:
        add("<p>No step response to show (no worst case with a stored trajectory).</p>")
    if any(_usable(s) for s in scenarios):
        add('<div class="figure">' + _figure_html(eta_over_parameters_spec(scenarios)) + "</div>")
        add(
            '<div class="figure">'
            + _figure_html(eta_over_scenarios_spec(scenarios, names))
            + "</div>"
        )

    # All scenarios
    add("<h2>All scenarios</h2>")
    rows = []
    for s in scenarios[:500]:
        status = _e(s.get("status", "—"))
        if s.get("status") != "ok":
            message = (s.get("error") or {}).get("message", "")
            status = f'<span class="bad">{status}</span> {_e(message)}'
        elif s.get("warnings"):
            status += f' <span class="warn">{_e("; ".join(s["warnings"]))}</span>'
        rows.append([*_scenario_cells(s, names, index_kpi), status])
    add(
        "<details><summary>Every scenario"
        + (
            f" (first 500 of {len(scenarios)}; all are in scenarios.csv)"
            if len(scenarios) > 500
            else ""
        )
        + "</summary>"
    )
    add(_table([*_scenario_columns(names, kpi_label), "status"], rows))
    add("</details>")

    body = "\n".join(parts)
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>Controller assessment: {_e(title)}</title>\n"
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<style>{_CSS}</style>\n"
        f'<script type="text/javascript">{_plotlyjs()}</script>\n'
        f"<script>{_PRINT_SCRIPT}</script>\n"
        f"</head>\n<body>\n{body}\n</body>\n</html>\n"
    )


def _vendor_now(controller: dict, key: str) -> str:
    """A vendor term of the controller under test, when it is a PID."""
    if controller.get("type") != "pid" or not _number(controller.get("kp")):
        return "—"
    span = float(controller.get("u_max", 100.0)) - float(controller.get("u_min", 0.0))
    terms = vendor_terms(
        float(controller["kp"]),
        controller.get("ti"),
        float(controller.get("td", 0.0)),
        u_range=span,
    )
    value = terms[key]
    return "none" if value is None else _fmt(value)
