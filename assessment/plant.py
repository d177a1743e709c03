"""What the open-loop runs of a scenario say about the plant, checked before its verdicts are
trusted: the sense in which y responds to u (against the controller's action), and whether
the plant is steady when the step comes (the quasi-steady state the method assumes).

Every check reads the runs the scenario made anyway (the steady-state search holds u at u_min
and at u_max for the initialization time), so none costs a simulation.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from assessment import requirements
from assessment.config import Config
from assessment.cosim import SteadyState
from assessment.errors import LoopcheckError
from assessment.fmu_description import describe_model

if TYPE_CHECKING:
    from assessment.scenario import PreparedScenario

#: The error code of a scenario whose controller acts against the plant's sense.
ACTION_MISMATCH = "action_mismatch"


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
        f"motion and it is not judged infeasible. Remedy: {remedy}"
    )


def units(cfg: Config) -> dict[str, str]:
    """The units of y, u and Kp of the config's loop (see
    :func:`assessment.requirements.loop_units`);
    K, % and %/K when the model description cannot be read."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            info = describe_model(cfg.system.resolve_fmu())
    except (LoopcheckError, OSError):
        return {"y": "K", "u": "%", "kp": "%/K"}
    s = cfg.system
    return requirements.loop_units(info, y=s.y, u=s.u, u_scale=s.u_scale)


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
    searched = [s for s in results if "sense" in (s.get("start") or {})]
    deaf = [s for s in searched if s["start"]["sense"] == 0]
    if deaf:
        notes.append(
            f"{cfg.system.y} does not respond to u ({cfg.system.u}) in {len(deaf)} of "
            f"{len(results)} scenarios: u held at either limit for the initialization time "
            f"ends at the same {cfg.system.y}. Check the mapping of u; an overwrite input acts "
            "only while its Boolean _activate input is true (set it under system.inputs)"
        )
    unsteady = [s for s in results if (s.get("start") or {}).get("steady") is False]
    if unsteady:
        notes.append(
            f"{len(unsteady)} of {len(results)} scenarios start from a plant that is not steady "
            f"(scenario {unsteady[0]['index']}: "
            + next((w for w in unsteady[0].get("warnings", []) if "not steady" in w), "")
            + ")"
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
