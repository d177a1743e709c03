"""A measured step replayed on the trend's model (``assessment.measured.replay_step``): the
loopcheck config of the trend's FMU and model version under a bundled system type's loop, the
controller the plant ran with, the trend's mapped FMU inputs as measured disturbances, and the
figure of the simulated response beside the measured one.

One window of simulation (the steady start and the step's window), short enough for the request.
"""

from __future__ import annotations

import math

import plotly.graph_objects as go
from plotly.subplots import make_subplots

from assessment import plots
from assessment.config import load_config
from assessment.measured import replay_step
from assessment.trends import Series
from models.registry import list_system_types, system_type
from webapp.assessments import blobs
from webapp.measured.models import Trend
from webapp.measured.steps import step_layout
from webapp.measured.trendfile import positive, variables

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


def replay_figure(result: dict, loop: dict, step: dict) -> go.Figure:
    """Measured and simulated y above, u below, over minutes since the step."""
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
    return step_layout(figure, f"step at {step['time']}: NRMSE of y {result['nrmse_y']:.4g}")
