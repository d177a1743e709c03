"""Measured step responses of a trend: found with the engine (``assessment.measured``) or at
times the user marks, with the same KPIs as a simulation, one figure per step, the before/after
comparison of two trends, and one step replayed on the trend's model (``replay_step``: the
trend's FMU and model version in a bundled system type's loop, the controller the plant ran
with, the trend's mapped FMU inputs as measured disturbances). A replay is one window of
simulation (the steady start and the step's window), short enough to run in the request."""

from __future__ import annotations

import math

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from assessment import kpi, plots
from assessment.config import load_config
from assessment.measured import assess_steps, compare, replay_step
from assessment.trends import Series
from models.registry import list_system_types, system_type
from webapp.assessments import blobs
from webapp.measured.models import Trend
from webapp.measured.trendfile import mapped_series, positive, variables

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
    units = series.units or {}
    return step_layout(
        figure,
        title,
        axis_title(loop["y"], units.get(loop["y"])),
        axis_title(loop["u"], units.get(loop["u"])),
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


def replay(trend: Trend, series: Series, step: dict, loop: dict, controller: dict) -> dict:
    """The engine's replay of ``step`` (one entry of the trend's measured steps)."""
    config = load_config(replay_config(trend, controller, series))
    return replay_step(
        config,
        series,
        step,
        r=loop["r"],
        y=loop["y"],
        u=loop["u"],
        disturbances=disturbances(trend, config, loop),
    )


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
