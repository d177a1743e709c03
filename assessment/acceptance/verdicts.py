"""Verdicts: each criterion on each scenario (or measured step), pass, fail or not applicable.

A verdict is {"status": "pass" | "fail" | "not_applicable", "value" (the criterion's unit, None
where there is none), "margin" (threshold - value, value - threshold for eta; negative
fails), "reason" (why not applicable, or why a figure without a value fails: "y is not in the
band ... at the end of the window")}. A scenario passes when every criterion that applies
passes, fails when one fails, and is not applicable when none applies: a failed or infeasible
scenario is judged by none (no controller reaches an infeasible one's setpoints).

:func:`assess` judges a run's results (``pipeline.summarize`` puts it into the summary as
``acceptance``): the tested controller on every scenario and, where the summary kept the
recommended suggestion's runs, the suggestion beside it ("with the suggested setting, 18 of 20
scenarios would pass"). :func:`judge_steps` judges measured step tests
(``assessment.measured.steps.step_runs``) by the same criteria.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from assessment.acceptance import measures
from assessment.acceptance.criteria import CriteriaSet, Criterion
from assessment.acceptance.measures import Run
from assessment.advice import kpi

PASS, FAIL, NOT_APPLICABLE = "pass", "fail", "not_applicable"


def judge(criterion: Criterion, run: Run) -> dict[str, Any]:
    """The verdict of one criterion on one run."""
    why = measures.applies(criterion, run)
    if why is not None:
        return _verdict(NOT_APPLICABLE, reason=why)
    value, why = measures.measure(criterion, run)
    if value is None:
        # A figure the run lacks by its own fault (never settles, never rises) fails.
        status = NOT_APPLICABLE if isinstance(why, measures.NotApplicable) else FAIL
        return _verdict(status, reason=str(why))
    margin = criterion.margin(value)
    if criterion.kpi == "oscillation":
        passed = not measures.oscillates(criterion, run)
    else:
        passed = criterion.passes(value)
    return _verdict(PASS if passed else FAIL, value=value, margin=margin)


def _verdict(status: str, *, value=None, margin=None, reason=None) -> dict[str, Any]:
    finite = lambda v: None if v is None or not math.isfinite(v) else float(v)  # noqa: E731
    return {"status": status, "value": finite(value), "margin": finite(margin), "reason": reason}


def judge_run(criteria: CriteriaSet, run: Run | None, reason: str | None = None) -> dict:
    """Every criterion on one run: {"status", "kind", "verdicts": {id: verdict}}; ``run``
    None makes each not applicable for ``reason``."""
    if run is None:
        verdicts = {c.id: _verdict(NOT_APPLICABLE, reason=reason) for c in criteria.criteria}
        kind = None
    else:
        verdicts = {c.id: judge(c, run) for c in criteria.criteria}
        kind = "setpoint_step" if run.setpoint_step else "disturbance_step"
    return {"status": overall(verdicts.values()), "kind": kind, "verdicts": verdicts}


def overall(verdicts: Iterable[Mapping[str, Any]]) -> str:
    statuses = [v["status"] for v in verdicts]
    if FAIL in statuses:
        return FAIL
    return PASS if PASS in statuses else NOT_APPLICABLE


def tally(criteria: CriteriaSet, judged: Sequence[Mapping[str, Any]], key: str) -> dict:
    """Counts of a list of judged runs (each with ``key`` naming it: "index" or "time"):
    {"n", "n_pass", "n_fail", "n_not_applicable", "failed": [names], "by_criterion": {id:
    {"n_pass", "n_fail", "n_not_applicable", "failed": [names]}}}."""
    by = {}
    for c in criteria.criteria:
        statuses = [(j[key], j["verdicts"][c.id]["status"]) for j in judged]
        by[c.id] = _counts(statuses)
    return {
        "n": len(judged),
        **_counts([(j[key], j["status"]) for j in judged]),
        "by_criterion": by,
    }


def _counts(statuses: Sequence[tuple[Any, str]]) -> dict[str, Any]:
    return {
        "n_pass": sum(s == PASS for _, s in statuses),
        "n_fail": sum(s == FAIL for _, s in statuses),
        "n_not_applicable": sum(s == NOT_APPLICABLE for _, s in statuses),
        "failed": [name for name, s in statuses if s == FAIL],
    }


def assess(
    acceptance: Mapping[str, Any],
    config: Mapping[str, Any],
    results: Iterable[Mapping[str, Any]],
    *,
    y_unit: str = "",
) -> dict[str, Any]:
    """The acceptance part of a summary: {"name", "template", "criteria" (each with its
    "label" and "scope_text"), "tested": {"scenarios": [{"index", "status", "kind",
    "verdicts"}], **tally}, "suggested": the same for the suggestion's runs (None where the
    summary kept none), "statement"}.

    ``results`` are the scenarios with their trajectories (tested and, where kept,
    suggested), in order of index; each is read once, so an iterator may load them one by
    one. ``config`` is the complete config (its initialization time, output limits, index KPI).
    """
    criteria = CriteriaSet.of(acceptance)
    tested, suggested, kept = [], [], False
    for s in results:
        tested.append(_judge_scenario(criteria, config, s, "tested"))
        suggested.append(_judge_scenario(criteria, config, s, "suggested"))
        kept = kept or bool(s.get("suggested"))
    out = {
        **criteria.to_dict(),
        "criteria": described(criteria, y_unit),
        "tested": {"scenarios": tested, **tally(criteria, tested, "index")},
        "suggested": {"scenarios": suggested, **tally(criteria, suggested, "index")}
        if kept
        else None,
    }
    out["statement"] = statement(out)
    return out


def described(criteria: CriteriaSet, y_unit: str) -> list[dict[str, Any]]:
    """The criteria as dicts with their "label" and "scope_text" for the reader."""
    return [
        {**c.to_dict(), "label": c.label(y_unit), "scope_text": c.scope_text()}
        for c in criteria.criteria
    ]


def _judge_scenario(
    criteria: CriteriaSet, config: Mapping[str, Any], s: Mapping[str, Any], which: str
) -> dict[str, Any]:
    head = {"index": s["index"]}
    if s.get("status") != "ok":
        message = (s.get("error") or {}).get("message") or "no reason given"
        return {**head, **judge_run(criteria, None, f"the scenario failed: {message}")}
    if s.get("feasible") is False:
        why = s.get("infeasible_reason") or "the plant cannot hold the setpoints"
        return {**head, **judge_run(criteria, None, f"infeasible: {why}")}
    part = s.get(which) or {}
    trajectory = part.get("trajectory")
    if trajectory is None:
        return {**head, **judge_run(criteria, None, f"no {which} run was kept")}
    return {**head, **judge_run(criteria, scenario_run(config, s, which))}


def scenario_run(config: Mapping[str, Any], s: Mapping[str, Any], which: str) -> Run:
    """The window of a scenario's tested or suggested run, with its eta."""
    sim = config["simulation"]
    h = float(sim["step"])
    t_step = round(float(sim["initialization_time"]) / h) * h
    start = s.get("start") or {}
    controller = config.get("controller") or {}
    trajectory = s[which]["trajectory"]
    eta = s.get("eta") if which == "tested" else _eta_of(config, s, trajectory, t_step)
    r_before = start.get("r")
    return Run.of_trajectory(
        trajectory,
        t_step=t_step,
        r_before=float(trajectory["r"][0]) if r_before is None else r_before,
        u_before=start.get("u"),
        u_min=float(controller.get("u_min", 0.0)),
        u_max=float(controller.get("u_max", 100.0)),
        eta=eta,
    )


def _eta_of(config, s, trajectory, t_step) -> float | None:
    """eta of a run that is not the tested one: KPI_opt / its own index KPI."""
    index = (config.get("kpi") or {}).get("index", "itae")
    optimum = ((s.get("reference") or {}).get("kpis") or {}).get(index)
    if optimum is None:
        return None
    run = Run.of_trajectory(trajectory, t_step=t_step, r_before=0.0, u_before=None)
    own = kpi.integral_kpi(index, run.tau, run.r - run.y)
    return optimum / own if own > 0 else None


def judge_steps(
    acceptance: Mapping[str, Any], steps: Sequence[Mapping[str, Any]], *, y_unit: str = ""
) -> dict[str, Any]:
    """Measured step tests by the criteria: {"criteria", "steps": [{"time", "t_step",
    "r_before", "r_after", "status", "kind", "verdicts"}], **tally, "statement"}. ``steps``
    are ``assessment.measured.steps.step_runs``: each with its "run" (a Run) or, for a step
    with a gap, its "reason"."""
    criteria = CriteriaSet.of(acceptance)
    judged = []
    for step in steps:
        head = {k: step.get(k) for k in ("time", "t_step", "r_before", "r_after")}
        judged.append({**head, **judge_run(criteria, step.get("run"), step.get("reason"))})
    out = {
        "criteria": described(criteria, y_unit),
        "steps": judged,
        **tally(criteria, judged, "time"),
    }
    applicable = out["n"] - out["n_not_applicable"]
    out["statement"] = (
        f"On the plant, {out['n_pass']} of {applicable} measured step"
        f"{'s' if applicable != 1 else ''} pass every criterion."
        if applicable
        else "No measured step could be judged."
    )
    return out


def statement(part: Mapping[str, Any]) -> str:
    """ "The tested controller passes every criterion on 3 of 13 scenarios; with the suggested
    setting, 10 of 13 would pass." (scenarios that are not applicable left out)."""
    tested = part["tested"]
    n = tested["n"] - tested["n_not_applicable"]
    if n == 0:
        return "No scenario could be judged: every one failed or is infeasible."
    text = f"The tested controller passes every criterion on {tested['n_pass']} of {n} scenarios"
    if tested["n_not_applicable"]:
        text += f" ({tested['n_not_applicable']} not applicable: failed or infeasible)"
    sug = part.get("suggested")
    if sug is None:
        return text + "."
    m = sug["n"] - sug["n_not_applicable"]
    text += f"; with the suggested setting, {sug['n_pass']} of {m} would pass"
    if sug["failed"]:
        text += f" (still failing: scenario{'s' if len(sug['failed']) > 1 else ''} "
        text += ", ".join(str(i) for i in sug["failed"]) + ")"
    return text + "."


def lines(part: Mapping[str, Any]) -> list[str]:
    """The verdicts in a few lines for the command line: the statement, then each criterion
    with its counts and the scenarios it fails, for the tested controller and the suggestion."""
    out = [f"acceptance ({part['name']}): {part['statement']}"]
    runs = [("tested", part["tested"]), ("suggested", part.get("suggested"))]
    for c in part["criteria"]:
        counts = []
        for which, judged in runs:
            if judged is None:
                continue
            by = judged["by_criterion"][c["id"]]
            text = f"{which} {by['n_pass']} pass, {by['n_fail']} fail"
            if by["failed"]:
                text += " (" + ", ".join(str(i) for i in by["failed"][:12])
                text += ", ..." if len(by["failed"]) > 12 else ""
                text += ")"
            counts.append(text + f", {by['n_not_applicable']} n/a")
        out.append(f"  {c['label']}, {c['scope_text']}: " + "; ".join(counts))
    return out
