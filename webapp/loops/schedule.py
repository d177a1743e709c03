"""Re-assessing a loop: when it is due (every N days, on a new trend, after a change of its
parameters), the run itself (the loop's last config with its current parameters and model
version), and what changed since the loop's run before it.

``run_due(loops, now=...)`` is what the periodic task calls; ``now`` is an argument so that a
test moves time on instead of waiting.
"""

from __future__ import annotations

import copy
import logging
from datetime import timedelta

from django.db import transaction
from django.db.models import Q
from django.utils import timezone

from assessment.errors import LoopcheckError
from models.registry import SYSTEM_TYPES
from webapp.assessments import workflow
from webapp.assessments.models import ACTIVE_STATUSES, Assessment, Status
from webapp.loops.models import Loop, LoopAssessment, Trigger

log = logging.getLogger(__name__)

_ENGINE_KEYS = ("kp", "ti", "td", "u_min", "u_max", "action")


def engine_controller(loop: Loop) -> dict:
    """The loop's controller as the engine's config takes it (a built-in PID)."""
    c = loop.controller
    out = {"type": "pid", **{k: c[k] for k in _ENGINE_KEYS if k in c}}
    out["td"] = float(out.get("td") or 0.0)
    return out


def last_run(loop: Loop) -> LoopAssessment | None:
    return loop.runs.select_related("assessment").order_by("-created_at").first()


def base_config(loop: Loop) -> dict:
    """The config a run of ``loop`` starts from: its last run's, else its bundled system
    type's plan; LoopcheckError when it has neither (an uploaded FMU needs a first assessment
    by hand, which says how its variables map)."""
    last = last_run(loop)
    if last is not None:
        return copy.deepcopy(last.assessment.config)
    if loop.system_type in SYSTEM_TYPES:
        preset = SYSTEM_TYPES[loop.system_type]["config"]
        return {
            "system": {"type": loop.system_type},
            "doe": copy.deepcopy(preset["doe"]),
            "simulation": copy.deepcopy(preset["simulation"]),
        }
    raise LoopcheckError(
        "the loop has no assessment to repeat and no bundled system type: run its first "
        "assessment from the assessment form",
        code="loop_no_config",
    )


def start_run(loop: Loop, trigger: str, *, user=None, now=None) -> LoopAssessment:
    """A new assessment of ``loop`` (its last config, current parameters and model version),
    linked to it and started."""
    config = base_config(loop)
    config["controller"] = engine_controller(loop)
    label = Trigger(trigger).label.lower()
    stamp = f" {now:%Y-%m-%d}" if now else ""
    name = f"{loop.name}: {label}{stamp}"[:200]
    config["name"] = name
    with transaction.atomic():
        assessment = Assessment.objects.create(
            site=loop.site,
            name=name,
            system_model=loop.system_model,
            config=config,
            created_by=user,
        )
        run = LoopAssessment.objects.create(loop=loop, assessment=assessment, trigger=trigger)
        if now is not None:  # the run's time is the scheduler's clock
            LoopAssessment.objects.filter(pk=run.pk).update(created_at=now)
            run.created_at = now
    workflow.start(assessment)
    return run


def link(loop: Loop, assessment_id) -> LoopAssessment:
    """Make an existing assessment of the loop's site one of the loop's runs (its next runs
    repeat its config); LoopcheckError when there is none such or it belongs to a loop."""
    try:
        assessment = Assessment.objects.get(site=loop.site, pk=int(assessment_id))
    except (TypeError, ValueError, Assessment.DoesNotExist):
        raise LoopcheckError("no such assessment at this site", code="loop_link") from None
    if LoopAssessment.objects.filter(assessment=assessment).exists():
        raise LoopcheckError("that assessment belongs to a loop already", code="loop_link")
    run = LoopAssessment.objects.create(loop=loop, assessment=assessment, trigger=Trigger.MANUAL)
    LoopAssessment.objects.filter(pk=run.pk).update(created_at=assessment.created_at)
    run.created_at = assessment.created_at
    return run


def due(loop: Loop, now) -> str | None:
    """Why ``loop`` should be re-assessed at ``now`` (a Trigger), or None. Nothing is due while
    one of its runs is active; a change of the parameters comes first, then a new trend, then
    the time."""
    runs = loop.runs.select_related("assessment")
    if runs.filter(assessment__status__in=ACTIVE_STATUSES).exists():
        return None
    last = runs.order_by("-created_at").first()
    since = last.created_at if last else None
    if loop.on_change and last is not None and loop.changes.filter(created_at__gt=since).exists():
        return Trigger.CHANGE
    if loop.on_new_trend:
        trends = loop.trends.filter(health__isnull=False)
        if since is not None:
            trends = trends.filter(created_at__gt=since)
        if trends.exists() and (last is not None or loop.system_type):
            return Trigger.TREND
    if loop.every_days and (since is None or now - since >= timedelta(days=loop.every_days)):
        if last is not None or loop.system_type:
            return Trigger.SCHEDULE
    return None


#: How long a check holds a loop it decides on (s): longer than starting a run takes.
CLAIM_S = 120.0


def claim(loop: Loop) -> bool:
    """Take ``loop`` for one check (an atomic UPDATE, on every database); False while another
    check holds it."""
    wall = timezone.now()
    free = Q(claimed_until__isnull=True) | Q(claimed_until__lt=wall)
    until = wall + timedelta(seconds=CLAIM_S)
    return Loop.objects.filter(free, pk=loop.pk).update(claimed_until=until) == 1


def release(loop: Loop) -> None:
    Loop.objects.filter(pk=loop.pk).update(claimed_until=None)


def run_due(loops, *, now) -> list[LoopAssessment]:
    """Start a run of every loop that is due at ``now``; a loop whose run cannot start is
    logged with its reason and the others go on. A loop that another check holds is left to
    it."""
    started = []
    for loop in loops:
        if not claim(loop):
            continue
        try:
            trigger = due(loop, now)
            if trigger is not None:
                started.append(start_run(loop, trigger, now=now))
        except (LoopcheckError, workflow.WorkflowError) as exc:
            log.warning("loop %s could not be re-assessed: %s", loop.pk, exc)
        finally:
            release(loop)
    return started


# --------------------------------------------------------------------------- what changed


def _summary_figures(assessment: Assessment) -> dict:
    s = assessment.summary or {}
    eta = s.get("eta") or {}
    return {
        "eta_mean": eta.get("mean"),
        "eta_worst": eta.get("min"),
        "worst_cases": list(s.get("worst_cases") or []),
        "infeasible": list(s.get("infeasible") or []),
        "controller": (assessment.config or {}).get("controller"),
    }


def _health_at(loop: Loop, when) -> dict | None:
    row = (
        loop.trends.filter(health__isnull=False, created_at__lte=when)
        .order_by("-created_at")
        .first()
    )
    return row.health if row else None


HEALTH_KEYS = ("mean_abs_error", "outside_band", "oscillation_index", "saturated")


def changes_between(before: LoopAssessment, after: LoopAssessment) -> dict:
    """What changed from one finished run of a loop to the next: eta mean and worst, worst
    cases, scenarios newly infeasible, the controller, and the health figures of the latest
    trend at each run."""
    a, b = _summary_figures(before.assessment), _summary_figures(after.assessment)
    ha, hb = _health_at(after.loop, before.created_at), _health_at(after.loop, after.created_at)
    return {
        "since": before.assessment_id,
        "eta_mean": [a["eta_mean"], b["eta_mean"]],
        "eta_worst": [a["eta_worst"], b["eta_worst"]],
        "worst_cases": [a["worst_cases"], b["worst_cases"]],
        "new_infeasible": sorted(set(b["infeasible"]) - set(a["infeasible"])),
        "controller": [a["controller"], b["controller"]],
        "health": {k: [(ha or {}).get(k), (hb or {}).get(k)] for k in HEALTH_KEYS},
    }


def record_changes(loop: Loop) -> int:
    """Store ``changes`` on every finished run of ``loop`` that has none yet (the first
    finished run has nothing to compare with: {}). Returns how many were stored."""
    done = list(
        loop.runs.select_related("assessment", "loop")
        .filter(assessment__status=Status.DONE)
        .order_by("created_at")
    )
    stored = 0
    for k, run in enumerate(done):
        if run.changes is not None:
            continue
        run.changes = changes_between(done[k - 1], run) if k else {}
        run.save(update_fields=["changes"])
        stored += 1
    return stored
