"""Measured step responses of a trend: found with the engine (``assessment.measured.steps``) or at
times the user marks, with the same KPIs as a simulation, one figure per step, the before/after
comparison of two trends, and what a replay of one step on the trend's model needs
(``replay_job``: the trend's FMU and model version in a bundled system type's loop, the
controller the plant ran with, the trend's mapped FMU inputs as measured disturbances). The
replay itself runs FMU code: a worker runs it in its sandbox (``replays``), never the web
process, so nothing here loads the FMU layer."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from assessment.advice import kpi
from assessment.config.loading import load_config
from assessment.measured.steps import assess_steps, compare, find_steps, loop_values
from assessment.measured.trends import Series
from assessment.report import plots
from models.registry import list_system_types, system_type
from webapp.assessments import blobs
from webapp.measured.models import Trend
from webapp.measured.trendfile import (
    default_unit,
    mapped_series,
    positive,
    user_unit,
    variables,
)

#: The loop's points and the step rule, with their defaults; steps: the times marked by the
#: user (h from the trend's first sample, comma separated), empty to find them.
DEFAULT_LOOP = {"r": None, "y": None, "u": None, "window": 1800.0, "min_size": 0.5, "steps": ""}
#: The longest assessment window of a step (s): one week.
MAX_WINDOW_S = 7 * 86400.0
#: Steps assessed per request at most (a page; ``offset`` gives the next ones), and marked
#: times at most.
MAX_STEPS = 200
#: Steps per trend that a before/after comparison takes at most (its first ones).
MAX_COMPARED = 1000


class StepsPage(NamedTuple):
    """Steps ``offset`` to ``offset + len(steps) - 1`` of the ``total`` a trend has, assessed."""

    series: Series
    steps: list[dict]
    total: int
    offset: int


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
    if loop["window"] > MAX_WINDOW_S:
        raise ValueError(f"window: at most {MAX_WINDOW_S:g} s (one week)")
    loop["steps"] = marked_hours(loop["steps"])
    return loop


def marked_hours(raw) -> list[float] | None:
    """The step times marked by the user: hours from the trend's first sample, increasing, as
    text (comma separated) or a list; None when none are marked. ValueError naming the field."""
    if raw is None or (isinstance(raw, str) and not raw.strip()):
        return None
    cells = raw.split(",") if isinstance(raw, str) else list(raw)
    if len(cells) > MAX_STEPS:
        raise ValueError(f"steps: at most {MAX_STEPS} marked times")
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


def measured_steps(
    trend: Trend, loop: dict, *, limit: int = MAX_STEPS, unit=None
) -> tuple[Series, list]:
    """The resampled trend and its first ``limit`` steps of ``loop`` with their KPIs, the
    setpoint and the process variable compared in ``unit`` (None: the unit the user sees y in,
    e.g. degC for a trend logged in degC, its KPIs of differences in K)."""
    page = steps_page(trend, loop, limit=limit, unit=unit)
    return page.series, page.steps


def steps_page(
    trend: Trend, loop: dict, *, offset: int = 0, limit: int = MAX_STEPS, unit=None
) -> StepsPage:
    """Steps ``offset`` to ``offset + limit - 1`` of ``loop`` with their KPIs, and how many the
    trend has: the steps are found on the whole trend (cheap), the KPIs computed for the page
    only (each window still cut at the next step). ``unit`` as in :func:`measured_steps`."""
    series = mapped_series(trend)
    # a setpoint logged without a unit beside a temperature: in the trend's temperature unit
    r_unit = default_unit(trend, loop["r"], series.units.get(loop["y"]))
    if r_unit:
        series.units[loop["r"]] = r_unit
    unit = unit or user_unit(trend, loop["y"])
    marked = loop.get("steps")
    if marked is None:
        found = find_steps(series.values[loop["r"]], min_size=loop["min_size"])
    else:
        times = marked_times(series, marked)
        found = [k for k in np.searchsorted(series.t, np.asarray(times) - 1e-6) if 0 < k]
    total = len(found)
    # One step past the page, so that the page's last window is cut at it too.
    page = [float(series.t[k]) for k in found[offset : offset + limit + 1]]
    steps = assess_steps(
        series,
        r=loop["r"],
        y=loop["y"],
        u=loop["u"],
        window=loop["window"],
        min_size=loop["min_size"],
        steps=page,
        unit=unit,
    )
    return StepsPage(series, steps[:limit], total, offset)


def step_number(raw) -> int:
    """The step number ``raw`` (0 is the first); ValueError naming the field."""
    try:
        return int(str(raw))
    except ValueError:
        raise ValueError(f"step: '{raw}' is not a step number") from None


def step_at(page: StepsPage, n: int) -> dict:
    """Step number ``n`` of the trend, from a page that holds it; ValueError naming the field."""
    if not 0 <= n < page.total:
        raise ValueError(f"step: there is no step {n} (the trend has {page.total} step(s))")
    step = page.steps[n - page.offset]
    if step["status"] != "ok":
        raise ValueError(f"step: step {n} cannot be replayed: {step['reason']}")
    return step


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
    # r and y in the step's one unit, u in %, as the KPIs have them
    shown, _ = loop_values(series, r=loop["r"], y=loop["y"], u=loop["u"], unit=step.get("unit"))
    for key, name, row, colour in (
        ("r", loop["r"], 1, plots.SETPOINT_COLOUR),
        ("y", loop["y"], 1, plots.TESTED_COLOUR),
        ("u", loop["u"], 2, plots.OPTIMAL_COLOUR),
    ):
        values = [v if math.isfinite(v) else None for v in shown[key][sl].tolist()]
        figure.add_trace(
            go.Scatter(x=minutes, y=values, name=name, mode="lines", line={"color": colour}),
            row=row,
            col=1,
        )
    title = f"step at {step['time']}: {step['r_before']:g} -> {step['r_after']:g}"
    units = series.units or {}
    return step_layout(
        figure,
        title,
        axis_title(loop["y"], step.get("unit") or units.get(loop["y"])),
        axis_title(loop["u"], "%"),
    )


def axis_title(name: str, unit: str | None) -> str:
    """A y axis's title: the point or variable with its unit, e.g. "Zuluft (degC)"."""
    return f"{name} ({unit})" if unit else name


def step_layout(figure: go.Figure, title: str, y_title: str = "", u_title: str = "") -> go.Figure:
    """The layout of a step's two rows (y above, u below) over minutes since the step, each
    axis titled with its unit."""
    figure.update_layout(
        template="plotly_white",
        title={"text": title},
        legend={"orientation": "h", "y": -0.15},
        margin={"l": 60, "r": 20, "t": 50, "b": 40},
    )
    figure.update_xaxes(title_text="time since the step (min)", row=2, col=1)
    figure.update_yaxes(title_text=y_title, row=1, col=1)
    figure.update_yaxes(title_text=u_title, row=2, col=1)
    return figure


#: The controller the plant ran with during the trend (kp in %/unit of y, ti and td in s) and
#: the bundled system type whose loop (y, u, fixed inputs and parameters) the FMU is run in.
DEFAULT_CONTROLLER = {"system_type": "reheater-pump-loop", "kp": "", "ti": "", "td": 0.0}


def controller_of(raw: dict) -> dict:
    """The system type and PI(D) of the replay; ValueError naming a bad field."""
    c = {
        **DEFAULT_CONTROLLER,
        **{k: raw[k] for k in DEFAULT_CONTROLLER if raw.get(k) not in (None, "")},
    }
    names = [t["name"] for t in list_system_types()]
    if c["system_type"] not in names:
        known = ", ".join(names)
        raise ValueError(f"system_type: '{c['system_type']}' is not a system type ({known})")
    for key in ("kp", "ti"):
        if c[key] in (None, ""):
            raise ValueError(f"{key}: give the controller's {key} the plant ran with")
        c[key] = positive(c, key)
    try:
        c["td"] = float(c["td"])
    except (TypeError, ValueError):
        raise ValueError("td must be a number") from None
    if not (math.isfinite(c["td"]) and c["td"] >= 0):
        raise ValueError("td must be >= 0")
    return c


def replay_config(trend: Trend, controller: dict, series: Series) -> dict:
    """The loopcheck config of the replay: the system type's loop (y, u, fixed inputs and
    parameters) on the trend's FMU (this host's copy) with its model version's parameter
    values over the type's, the controller, and the trend's step."""
    model = trend.system_model
    config = system_type(controller["system_type"])
    system = config["system"]
    system.pop("model", None)
    system["fmu"] = str(blobs.fmu_path(model))
    system["parameters"] = {**system.get("parameters", {}), **model.parameters}
    config["simulation"]["step"] = series.step
    config.update(
        name=f"replay of {trend.name}",
        controller={
            "type": "pid",
            "kp": controller["kp"],
            "ti": controller["ti"],
            "td": controller["td"],
        },
    )
    return config


def disturbances(trend: Trend, config, loop: dict) -> dict[str, str]:
    """FMU input -> trend point for every mapped point on an input of the FMU other than the
    loop's actuator (the controller drives that one)."""
    known = variables(trend.system_model)
    loop_points = {loop["r"], loop["y"], loop["u"]}
    return {
        m["variable"]: point
        for point, m in sorted(trend.mapping.items())
        if known.get(m["variable"], {}).get("causality") == "input"
        and m["variable"] != config.system.u
        and point not in loop_points
    }


def replay_job(trend: Trend, loop: dict, controller: dict, n) -> tuple:
    """The arguments of the engine's replay (``assessment.measured.replay``) for step ``n`` of ``loop`` (as
    ``loop_of`` gives it) with ``controller`` (as ``controller_of`` gives it): the config (with
    this host's copy of the FMU), the series, the step and the keywords. ValueError naming a
    bad field."""
    page = steps_page(trend, loop, offset=n, limit=1)
    step = step_at(page, n)
    series = page.series
    config = replay_config(trend, controller, series)
    keywords = {
        "r": loop["r"],
        "y": loop["y"],
        "u": loop["u"],
        "disturbances": disturbances(trend, load_config(config, check_model=False), loop),
    }
    return config, series, step, keywords


def replay_figure(result: dict, loop: dict, step: dict, units: dict | None = None) -> go.Figure:
    """Measured and simulated y above, u below, over minutes since the step; units: "y" and
    "u" -> the unit they are compared in, for the axis titles."""
    minutes = [t / 60.0 for t in result["t"]]
    figure = make_subplots(rows=2, cols=1, shared_xaxes=True, row_heights=[0.65, 0.35])
    for key, name, row in ((("y", loop["y"], 1)), ("u", loop["u"], 2)):
        for source, colour, dash in (
            ("measured", plots.TESTED_COLOUR, "solid"),
            ("simulated", plots.OPTIMAL_COLOUR, "dash"),
        ):
            values = [v if math.isfinite(v) else None for v in result[source][key]]
            figure.add_trace(
                go.Scatter(
                    x=minutes,
                    y=values,
                    name=f"{name} {source}",
                    mode="lines",
                    line={"color": colour, "dash": dash},
                ),
                row=row,
                col=1,
            )
    units = units or {}
    return step_layout(
        figure,
        f"step at {step['time']}: NRMSE of y {result['nrmse_y']:.4g}",
        axis_title(loop["y"], units.get("y")),
        axis_title(loop["u"], units.get("u")),
    )


def replay_units(trend: Trend, controller: dict) -> dict[str, str | None]:
    """The units a replay compares y and u in: those of the system type's FMU variables."""
    system = system_type(controller["system_type"])["system"]
    known = variables(trend.system_model)
    return {k: known.get(system.get(k) or "", {}).get("unit") for k in ("y", "u")}
