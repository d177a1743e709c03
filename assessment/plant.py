"""What the open-loop runs of a scenario say about the plant, checked before its verdicts are
trusted: the sense in which y responds to u (against the controller's action).

Every check reads the runs the scenario made anyway (the steady-state search holds u at u_min
and at u_max for the initialization time), so none costs a simulation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from assessment.config import Config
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
    return (
        f"wrong action: {cfg.system.y} {'rises' if sense > 0 else 'falls'} with u "
        f"({at_min:.6g} with u held at {u_min:g} %, {at_max:.6g} at {u_max:g} % for the "
        f"initialization time) but the controller is {stated}-acting, so its loop would run "
        f"away from the setpoint; set controller.action to '{needed}' (or 'auto' to take the "
        "plant's sense), or check the mapping of u"
    )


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
    if cfg.controller.get("action") == "auto":
        chosen = sorted({(s.get("start") or {}).get("action") for s in results} - {None})
        if chosen:
            notes.append(
                "controller.action 'auto': the plant's sense gives "
                + " and ".join(f"'{a}'" for a in chosen)
                + " action (the tested PID, the references and the suggestion act so)"
            )
    return notes
