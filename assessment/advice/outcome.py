"""What became of a scenario: one status word and its reason, for every page, table, figure,
CSV and API answer.

A scenario result of ``pipeline.run_scenario`` carries ``status`` ("ok" | "failed") and flags
(``feasible``; ``start_saturated`` where the plant starts at an output limit). This module is the
one place that turns them into what the user reads: a status, whether the scenario counts in
the eta statistics, the reason, and notes. Tables sort by ``ORDER``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

OK = "ok"
INFEASIBLE = "infeasible"
FAILED = "failed"

#: Sort order of the statuses (the column "status" sorts by it): usable results first.
ORDER = {OK: 0, INFEASIBLE: 1, FAILED: 2}

#: What a status means, in one sentence for a tooltip or a legend.
MEANING = {
    OK: "simulated and assessed",
    INFEASIBLE: (
        "no controller can reach this scenario's setpoints: left out of η, the worst cases and "
        "the suggestion"
    ),
    FAILED: "the simulation failed: no result",
}

#: Words a sentence of the feasibility check ends with (results stored before the reason had
#: its own field carry it among the warnings only).
_INFEASIBLE_MARK = "no controller can reach it"

START_SATURATED_NOTE = (
    "starts with the controller output at a limit: the step response begins saturated"
)


@dataclass(frozen=True)
class Outcome:
    """status: OK, INFEASIBLE or FAILED; counted: in the eta statistics; reason: why the
    scenario is not counted ("" when it is); notes: what else the reader should know."""

    status: str
    counted: bool
    reason: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def feasible(self) -> bool | None:
        """False for an infeasible scenario, None when unknown (a failed run), else True."""
        if self.status == INFEASIBLE:
            return False
        return None if self.status == FAILED else True

    @property
    def order(self) -> int:
        return ORDER[self.status]


def of(scenario: Mapping[str, Any]) -> Outcome:
    """The outcome of one scenario result (results.json shape: "status", "feasible",
    "infeasible_reason", "start_saturated", "error", "warnings"; missing keys are fine)."""
    return decide(
        status=scenario.get("status"),
        feasible=scenario.get("feasible"),
        reason=scenario.get("infeasible_reason"),
        error=scenario.get("error"),
        warnings=scenario.get("warnings") or (),
        start_saturated=bool(scenario.get("start_saturated")),
    )


def decide(
    *,
    status: str | None,
    feasible: bool | None = None,
    reason: str | None = None,
    error: Mapping[str, Any] | None = None,
    warnings: tuple[str, ...] | list[str] = (),
    start_saturated: bool = False,
) -> Outcome:
    """The outcome from the result's fields (see :func:`of`); a status already decided
    ("infeasible") comes back as it is."""
    notes = (START_SATURATED_NOTE,) if start_saturated else ()
    if status not in (OK, INFEASIBLE):
        message = (error or {}).get("message") or "unknown reason"
        return Outcome(FAILED, counted=False, reason=str(message), notes=notes)
    if status == INFEASIBLE or feasible is False:
        if not reason:
            reason = next((w for w in warnings if _INFEASIBLE_MARK in w), MEANING[INFEASIBLE])
        return Outcome(INFEASIBLE, counted=False, reason=str(reason), notes=notes)
    return Outcome(OK, counted=True, notes=notes)


def public(scenario: Mapping[str, Any]) -> dict:
    """A scenario result as results.json and the API show it: ``status`` is the outcome's
    (ok, infeasible, failed), with ``feasible`` and ``reason`` ("" when it counts) next to it,
    and ``eta`` only where it counts (so the mean of the column is the page's mean).
    ``pipeline.summarize`` takes the results as ``run_scenario`` returned them, not these."""
    o = of(scenario)
    out = {**scenario, "status": o.status, "feasible": o.feasible, "reason": o.reason}
    if not o.counted:
        out["eta"] = None  # no controller reaches the setpoints: the ratio means nothing
    return out
