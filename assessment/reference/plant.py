"""What the open-loop runs of a scenario say about the plant, checked before its verdicts are
trusted: the sense in which y responds to u (against the controller's action), and whether
the plant is steady when the step comes (the quasi-steady state the method assumes).

Every check reads the runs the scenario made anyway (the steady-state search holds u at u_min
and at u_max for the initialization time), so none costs a simulation.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from assessment.config import requirements
from assessment.config.loading import Config
from assessment.errors import LoopcheckError
from assessment.fmi.fmu_description import ModelInfo, VariableInfo, describe_model
from assessment.loop.cosim import SteadyState

if TYPE_CHECKING:
    from assessment.loop.scenario import PreparedScenario

#: The error code of a scenario whose controller acts against the plant's sense.
ACTION_MISMATCH = "action_mismatch"
#: The error code of a scenario whose plant does not respond to u.
NOT_RESPONDING = "plant_not_responding"
#: y "does not respond" to u when, held at u_min and at u_max for the initialization time, it
#: ends less than this share of the setpoint's largest change apart (without a change: of y's
#: declared range, else of |y|): numerical noise, not an actuator.
RESPONSE_SHARE = 0.01


def action_mismatch(cfg: Config, prep: PreparedScenario) -> str | None:
    """Why the stated action cannot control this plant (a verdict with the figures and the
    remedy), or None: y rises with u but the controller is reverse-acting, or the other way.
    None for action "auto" and for a plant whose y did not respond to u."""
    stated = cfg.controller.get("action", "direct")
    sense = prep.start.sense
    if stated == "auto" or sense == 0 or (sense > 0) == (stated == "direct"):
        return None
    c = cfg.controller
    u_min, u_max = float(c.get("u_min", 0.0)), float(c.get("u_max", 100.0))
    lo, hi = prep.start.y_span
    at_min, at_max = (lo, hi) if sense > 0 else (hi, lo)
    needed = "direct" if sense > 0 else "reverse"
    unit = units(cfg)
    y_unit = "" if unit["y"] == "1" else f" {unit['y']}"
    return (
        f"wrong action: {cfg.system.y} {'rises' if sense > 0 else 'falls'} with u "
        f"({at_min:.6g}{y_unit} with u held at {u_min:g} {unit['u']}, {at_max:.6g}{y_unit} at "
        f"{u_max:g} {unit['u']} for the "
        f"initialization time) but the controller is {stated}-acting, so its loop would run "
        f"away from the setpoint; set controller.action to '{needed}' (or 'auto' to take the "
        "plant's sense), or check the mapping of u"
    )


def unsteady_start(
    start: SteadyState,
    *,
    r_before: float,
    r: np.ndarray,
    settling_band: float,
    late_span: float,
    y_name: str,
    me_hint: bool,
) -> str | None:
    """Why the plant is not at a quasi-steady state when the step comes (a warning with the
    figures and the remedy), or None.

    The start is not steady when y changes over the last 10 % of the initialization
    (``late_span`` s: ``start.drift`` end to end, or ``start.swing`` peak to peak) by more than
    the settling band of the setpoint's largest change from r_before: KPIs measured against
    that band would hold the plant's own motion. A setpoint that never changes gives None.
    me_hint: the FMU runs as co-simulation and also supports model exchange.
    """
    change = float(np.max(np.abs(np.asarray(r, dtype=float) - r_before))) if len(r) else 0.0
    if change == 0:
        return None
    band = settling_band * change
    motion = max(abs(start.drift), start.swing)
    if not motion > band:
        return None
    remedy = "a longer simulation.initialization_time"
    if me_hint:
        remedy += (
            " or system.fmi_type 'me' (a co-simulation solver with a fixed step can oscillate)"
        )
    remedy += ", or a smaller simulation.step"
    return (
        f"the plant is not steady at the step: {y_name} still moves over the last "
        f"{late_span:g} s of the initialization (change {start.drift:+.4g}, swing "
        f"{start.swing:.4g}), more than the settling band ({100 * settling_band:g} % of the "
        f"setpoint change {change:.4g}, i.e. {band:.4g}); this scenario's KPIs include that "
        "motion, and whether its setpoints can be reached is judged by where y goes with u "
        f"held at the output's limits. Remedy: {remedy}"
    )


def _response_scale(change: float, y: VariableInfo | None, level: float) -> tuple[float, str]:
    """What the response of y is measured against: (the value, a phrase naming it)."""
    if change > 0:
        return change, f"the setpoint's change ({change:.4g})"
    try:
        lo, hi = float(y.min), float(y.max)  # type: ignore[union-attr, arg-type]
    except (AttributeError, TypeError, ValueError):
        lo = hi = math.nan
    if math.isfinite(lo) and math.isfinite(hi) and hi > lo:
        return hi - lo, f"y's declared range ({hi - lo:.4g})"
    return max(abs(level), 1.0), f"|y| ({max(abs(level), 1.0):.4g})"


def switches(info: ModelInfo, inputs: Mapping[str, Any], u: str) -> list[str]:
    """Boolean inputs of the model that look like the switch of an overwrite (``*_activate``,
    ``*Activate``) and are not held true under system.inputs; those named like u first."""
    held = {k for k, v in inputs.items() if v not in (False, 0, "false", None)}
    found = [
        v.name
        for v in info.variables
        if v.causality == "input" and v.type == "Boolean" and "activ" in v.name.lower()
    ]
    stem = u.lower().removesuffix("_u").split("_")[0]
    found = [n for n in found if n not in held]
    return sorted(found, key=lambda n: (not n.lower().startswith(stem), n))


def not_responding(
    cfg: Config, start: SteadyState, info: ModelInfo, *, change: float
) -> str | None:
    """Why y does not respond to u (the verdict with the figures and the remedy), or None.

    Judged on the steady-state search's runs with u held at u_min and at u_max: they end less
    than :data:`RESPONSE_SHARE` of the setpoint's largest ``change`` apart (see
    :func:`_response_scale`). None when the search did not run."""
    lo, hi = start.y_span
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    s, c = cfg.system, cfg.controller
    scale, what = _response_scale(change, info.variable(s.y), start.y)
    if hi - lo >= RESPONSE_SHARE * scale:
        return None
    u_min, u_max = float(c.get("u_min", 0.0)), float(c.get("u_max", 100.0))
    found = switches(info, s.inputs, s.u)
    if found:
        remedy = (
            f"an overwrite input acts only while its Boolean switch is true: set "
            f"{', '.join(found[:3])} true under system.inputs (e.g. "
            f'"inputs": {{"{found[0]}": true}}), or check the mapping of u'
        )
    else:
        remedy = f"check the mapping of u (system.u = {s.u}) and that it acts on {s.y}"
    return (
        f"{s.y} does not respond to u ({s.u}): held at {u_min:g} and at {u_max:g} for the "
        f"initialization time it ends at {lo:.8g} and {hi:.8g}, {hi - lo:.3g} apart, less than "
        f"{100 * RESPONSE_SHARE:g} % of {what}; no controller can move it. Remedy: {remedy}"
    )


def unsteady_verdict(
    start: SteadyState, r: np.ndarray, *, y_name: str, limits: tuple[float, float]
) -> str | None:
    """For a start that is not steady: why the window's setpoints cannot be judged reachable
    (infeasible, or not judged), or None when the runs at the output's limits end on both
    sides of them.

    A setpoint beyond where the run at the helpful limit ends is infeasible when y there
    moves away from it (or stands still) at the end of the initialization, and not judged
    when y still moves towards it: where it gets to is past what the runs showed."""
    (y_min, d_min), (y_max, d_max) = start.at_limits
    if not all(math.isfinite(v) for v in (y_min, y_max, d_min, d_max)):
        return None
    lo, hi = min(y_min, y_max), max(y_min, y_max)
    r_lo, r_hi = float(np.min(r)), float(np.max(r))
    if lo <= r_lo and r_hi <= hi:
        return None
    above = r_hi > hi  # y would have to rise beyond every run's end
    target = r_hi if above else r_lo
    at_max = (y_max >= y_min) == above
    end, drift = (y_max, d_max) if at_max else (y_min, d_min)
    limit = f"{limits[1] if at_max else limits[0]:g} ({'u_max' if at_max else 'u_min'})"
    toward = drift > 0 if above else drift < 0
    moving = f"{'rising' if drift > 0 else 'falling' if drift < 0 else 'standing'} ({drift:+.4g})"
    seen = (
        f"with u held at {limit} for the initialization time {y_name} ends at {end:.6g}, still "
        f"{moving} over its last 10 %, "
    )
    if toward:
        return (
            f"not judged: the plant is not steady at the step and the setpoint {target:g} lies "
            f"beyond what it reaches: {seen}towards the setpoint; whether it gets there lies "
            "past the runs. Remedy: a longer simulation.initialization_time"
        )
    return (
        f"the plant cannot reach the setpoint {target:g}: {seen}away from it, at the output's limit"
    )


def units(cfg: Config) -> dict[str, Any]:
    """The units of y, u and Kp of the config's loop (see
    :func:`assessment.config.requirements.loop_units`) and, as "variables", those of the
    disturbances the model description declares (variable -> unit: the scenario parameters'
    units in the reports); K, % and %/K when the model description cannot be read."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            info = describe_model(cfg.system.resolve_fmu())
    except (LoopcheckError, OSError):
        return {"y": "K", "u": "%", "kp": "%/K"}
    s = cfg.system
    declared = {
        d.variable: var.unit
        for d in cfg.doe.disturbances
        if d.variable and (var := info.variable(d.variable)) is not None and var.unit
    }
    return {**requirements.loop_units(info, y=s.y, u=s.u, u_scale=s.u_scale), "variables": declared}


def run_warnings(cfg: Config, results: Sequence[Mapping[str, Any]]) -> list[str]:
    """What the whole run should say about the plant once (not per scenario): a wrong action,
    and the action that "auto" chose."""
    notes = []
    mismatched = [s for s in results if (s.get("error") or {}).get("code") == ACTION_MISMATCH]
    if mismatched:
        notes.append(
            f"{len(mismatched)} of {len(results)} scenarios not assessed: "
            + mismatched[0]["error"]["message"]
        )
    deaf = [s for s in results if (s.get("error") or {}).get("code") == NOT_RESPONDING]
    if deaf:
        notes.append(
            f"{len(deaf)} of {len(results)} scenarios not assessed: " + deaf[0]["error"]["message"]
        )
    unsteady = [s for s in results if (s.get("start") or {}).get("steady") is False]
    if unsteady:
        notes.append(
            f"{len(unsteady)} of {len(results)} scenarios start from a plant that is not steady "
            f"(scenario {unsteady[0]['index']}: "
            + next((w for w in unsteady[0].get("warnings", []) if "not steady" in w), "")
            + ")"
        )
    solver = [
        (s["index"], w)
        for s in results
        for w in s.get("warnings", [])
        if w.startswith("model exchange: ")
    ]
    if solver:
        notes.append(
            f"model exchange met trouble it got past in {len(solver)} of {len(results)} "
            f"scenarios (scenario {solver[0][0]}: "
            f"{solver[0][1].removeprefix('model exchange: ')})"
        )
    if cfg.controller.get("action") == "auto":
        chosen = sorted({(s.get("start") or {}).get("action") for s in results} - {None})
        if chosen:
            notes.append(
                "controller.action 'auto': the plant's sense gives "
                + " and ".join(f"'{a}'" for a in chosen)
                + " action (the tested PID, the references and the suggestion act so)"
            )
    return notes
