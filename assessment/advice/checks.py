"""The checks of a parameter set on one run: the constraints of ``suggestion.constraints``.

One closed-loop run of a prepared scenario gives the index KPI, the overshoot of its setpoint
step (%), the actuator reversals per hour (hysteresis counting,
``oscillation.count_reversals``) and whether it oscillates at the end
(``oscillation.detect_oscillation``). ``violations`` says in words which limits a run breaks,
``excess`` by how much (for the robust search's penalty).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from assessment.advice import kpi, oscillation
from assessment.config.loading import Config
from assessment.errors import LoopcheckError, SimulationError
from assessment.loop import prepared

Gains = tuple[float, float | None, float]


@dataclass(frozen=True)
class Constraints:
    """``suggestion.constraints`` of a config: max_overshoot (%), overshoot_floor (unit of y:
    an overshoot below it passes), max_reversals_per_hour,
    reversal_deadband (% of the output range), the oscillation detector's settings (check,
    amplitude in the unit of y, count, min_half_period in s) and the margin limits (None: not
    a constraint)."""

    max_overshoot: float | None
    overshoot_floor: float
    max_reversals_per_hour: float | None
    reversal_deadband: float
    check_oscillation: bool
    amplitude: float
    count: int
    min_half_period: float
    min_gain_margin: float | None
    min_phase_margin: float | None
    max_ms: float | None

    @classmethod
    def of(cls, cfg: Config) -> Constraints:
        c = dict((cfg.data.get("suggestion") or {}).get("constraints") or {})
        osc = c.get("oscillation") or {}
        return cls(
            max_overshoot=c.get("max_overshoot", 10.0),
            overshoot_floor=float(c.get("overshoot_floor", 0.0)),
            max_reversals_per_hour=c.get("max_reversals_per_hour", 20.0),
            reversal_deadband=float(c.get("reversal_deadband", 1.0)),
            check_oscillation=bool(osc.get("check", True)),
            amplitude=float(osc.get("amplitude", 0.2)),
            count=int(osc.get("count", 4)),
            min_half_period=float(osc.get("min_half_period", 10.0)),
            min_gain_margin=c.get("min_gain_margin"),
            min_phase_margin=c.get("min_phase_margin"),
            max_ms=c.get("max_ms"),
        )

    def tightened(self, share: float) -> Constraints:
        """The same constraints with the overshoot and reversal limits (and the overshoot
        floor) scaled by ``share``."""

        def scaled(v: float | None) -> float | None:
            return None if v is None else v * share

        return dataclasses.replace(
            self,
            max_overshoot=scaled(self.max_overshoot),
            overshoot_floor=self.overshoot_floor * share,
            max_reversals_per_hour=scaled(self.max_reversals_per_hour),
        )

    @property
    def uses_margins(self) -> bool:
        return any(
            v is not None for v in (self.min_gain_margin, self.min_phase_margin, self.max_ms)
        )


def trajectory_checks(prep: Any, trajectory: Any, constraints: Constraints) -> dict[str, Any]:
    """The checks of one closed-loop run of a prepared scenario over its window: the index KPI,
    overshoot (% of the step, and in the unit of y; None without a setpoint step), reversals per
    hour, whether it oscillates and the largest half-cycle amplitude (unit of y) in the second
    half of the window."""
    cfg = prep.cfg
    t = np.asarray(trajectory.t, dtype=float)
    r = np.asarray(trajectory.r, dtype=float)
    y = np.asarray(trajectory.y, dtype=float)
    tau = t - prep.t_step
    e = r - y
    hours = max(float(tau[-1] - tau[0]), 1e-9) / 3600.0
    c = cfg.controller
    span = float(c.get("u_max", 100.0)) - float(c.get("u_min", 0.0))
    u = np.concatenate([[prep.start.u], np.asarray(trajectory.u, dtype=float)])
    reversals = oscillation.count_reversals(u, deadband=constraints.reversal_deadband * span / 100)
    osc = oscillation.detect_oscillation(
        tau,
        e,
        amplitude=constraints.amplitude,
        count=constraints.count,
        min_half_period=constraints.min_half_period,
    )
    value = kpi.integral_kpi(cfg.kpi.index, tau, e) if np.all(np.isfinite(e)) else math.inf
    over = kpi.overshoot(y, prep.r_before, float(r[-1]))
    step = abs(float(r[-1]) - prep.r_before)
    return {
        "kpi": value,
        "overshoot": None if math.isnan(over) else over,
        "overshoot_abs": None if math.isnan(over) else over * step / 100.0,
        "reversals_per_hour": reversals / hours,
        "oscillating": osc.oscillating,
        "oscillation_amplitude": osc.amplitude,
        "feasible": prep.infeasible is None,
        "failed": None,
    }


def evaluate_checks(
    config_json: str,
    parameters_json: str,
    candidates: Sequence[Sequence[float | None]],
    u_start: float | None = None,
) -> list[dict[str, Any]]:
    """``trajectory_checks`` of each (kp, ti, td) on one scenario, like
    ``pipeline.evaluate_candidates`` (same arguments, same per-process prepared scenarios, so a
    pool's ``map_fn`` sends it where the scenario is prepared). A run that fails gives
    {"failed": reason, "kpi": inf}."""
    try:
        prep = prepared.prepared(config_json, parameters_json, u_start)
    except LoopcheckError as exc:
        return [_failed(exc.message)] * len(candidates)
    return _checks_of(prep, candidates)


def _checks_of(prep: Any, candidates: Sequence[Sequence[float | None]]) -> list[dict[str, Any]]:
    """``trajectory_checks`` of each set on a prepared scenario."""
    cons = Constraints.of(prep.cfg)
    out = []
    for x in candidates:
        try:
            trajectory = prep.simulate(prep.cfg.reference_pid(*x), record=False)
        except SimulationError as exc:
            out.append(_failed(exc.message))
            continue
        out.append(trajectory_checks(prep, trajectory, cons))
    return out


def evaluate_point(
    config_json: str,
    parameters_json: str,
    candidates: Sequence[Sequence[float | None]],
    u_start: float | None = None,
) -> list[dict[str, Any]]:
    """``evaluate_checks`` for an operating point that only checks: a point whose setpoints the
    plant cannot hold is not simulated ({"feasible": False} for each set)."""
    try:
        prep = prepared.prepared(config_json, parameters_json, u_start, point=True)
    except LoopcheckError as exc:
        return [_failed(exc.message)] * len(candidates)
    if prep.infeasible is not None:
        return [{"kpi": None, "failed": None, "feasible": False}] * len(candidates)
    return _checks_of(prep, candidates)


def recorded_runs(
    config_json: str,
    parameters_json: str,
    candidates: Sequence[Sequence[float | None]],
    u_start: float | None = None,
) -> list[dict[str, Any] | None]:
    """The trajectory (``Trajectory.to_dict``: t, y, r, u, z, outputs over the window) of each
    (kp, ti, td) on one scenario, as the tested and optimal runs keep theirs; None where the run
    fails. Arguments as ``evaluate_checks``."""
    try:
        prep = prepared.prepared(config_json, parameters_json, u_start)
    except LoopcheckError:
        return [None] * len(candidates)
    out: list[dict[str, Any] | None] = []
    for x in candidates:
        try:
            out.append(prep.simulate(prep.cfg.reference_pid(*x)).to_dict())
        except SimulationError:
            out.append(None)
    return out


def point_feasibility(
    config_json: str,
    parameters_json: str,
    candidates: Sequence[Sequence[float | None]] = (),
    u_start: float | None = None,
) -> list[dict[str, Any]]:
    """Whether the plant can hold an operating point's setpoints, without a closed-loop run:
    [{"feasible", "start_saturated", "failed", "y_span", "steady"}] (one row; the arguments of
    ``evaluate_point``, so a pool sends it where the point is prepared, and its closed-loop
    runs find it there). ``y_span``: [low, high] y that the plant holds with the output at its
    limits at the point's inputs (the steady-state search's runs; null where not searched);
    ``steady``: whether the plant was steady at the step (the verdict is then ``y_span``'s)."""
    try:
        prep = prepared.prepared(config_json, parameters_json, u_start, point=True)
    except LoopcheckError as exc:
        return [{"feasible": False, "start_saturated": False, "failed": exc.message}]
    lo, hi = prep.start.y_span
    return [
        {
            "feasible": prep.infeasible is None,
            "start_saturated": bool(prep.start_saturated),
            "failed": None,
            "y_span": [lo, hi] if math.isfinite(lo) and math.isfinite(hi) else None,
            "steady": prep.unsteady is None,
        }
    ]


def _failed(reason: str) -> dict[str, Any]:
    return {"kpi": math.inf, "failed": reason, "feasible": None}


def violations(row: Mapping[str, Any] | None, cons: Constraints) -> list[str]:
    """Why one run breaks the constraints (sentences), empty if it meets them."""
    if row is None:
        return ["not simulated"]
    if row.get("failed"):
        return [f"the run failed: {row['failed']}"]
    out = []
    if row.get("kpi") is None or not math.isfinite(row["kpi"]):
        out.append("the run diverged")
    os_, limit = row.get("overshoot"), cons.max_overshoot
    if limit is not None and os_ is not None and _overshoots(row, cons):
        out.append(f"overshoot {os_:.1f} % above {limit:g} %")
    rev, limit = row.get("reversals_per_hour"), cons.max_reversals_per_hour
    if limit is not None and rev is not None and rev > limit + 1e-9:
        out.append(f"{rev:.1f} actuator reversals per hour, above {limit:g}")
    if cons.check_oscillation and row.get("oscillating"):
        out.append(
            f"sustained oscillation (half-cycles up to {row['oscillation_amplitude']:.2g} in "
            f"amplitude, above {cons.amplitude:g})"
        )
    return out


def excess(row: Mapping[str, Any] | None, cons: Constraints) -> float:
    """How far one run is from meeting the constraints: 0 when it meets them, else the sum of
    each excess relative to its limit (a failed, diverged or oscillating run counts 1 each)."""
    if row is None or row.get("failed") or not math.isfinite(row.get("kpi") or math.inf):
        return 1.0
    total = 0.0
    if _overshoots(row, cons):
        total += (row["overshoot"] - cons.max_overshoot) / max(cons.max_overshoot, 1.0)
    if cons.max_reversals_per_hour is not None:
        limit = cons.max_reversals_per_hour
        total += max(0.0, row["reversals_per_hour"] - limit) / max(limit, 1.0)
    if cons.check_oscillation and row.get("oscillating"):
        total += 1.0
    return total


def _overshoots(row: Mapping[str, Any], cons: Constraints) -> bool:
    """Whether a run's overshoot breaks the limit: above max_overshoot % of its step and at
    least overshoot_floor in the unit of y."""
    os_ = row.get("overshoot")
    if cons.max_overshoot is None or os_ is None or os_ <= cons.max_overshoot + 1e-9:
        return False
    return (row.get("overshoot_abs") or 0.0) >= cons.overshoot_floor
