"""Starting, cancelling and storing an assessment's run; the Celery canvas lives in tasks.py,
and the lifecycle sends its tasks through ``sending`` (it never imports the task bodies).

The run: ``plan`` (DOE) -> a chord of per-scenario tasks (each stores its scenarios as they
finish) -> ``summarize``. Every start draws a new ``run_token``; tasks carry it and do nothing
when it is not the assessment's current one, so tasks of a cancelled or restarted run are inert.
Task ids derive from the assessment, the token and the batch, so cancel can revoke them.
"""

from __future__ import annotations

import logging
import math
import uuid

from django.db import transaction
from django.utils import timezone

from webapp.assessments import sending, signals, timeseries
from webapp.assessments.models import ACTIVE_STATUSES, Assessment, ScenarioResult, Status

log = logging.getLogger("webapp.workflow")

#: A task round trip costs about one simulation: beyond this many tasks, scenarios are batched.
MAX_TASKS = 64


class WorkflowError(Exception):
    """An action that the assessment's state does not allow (e.g. starting a running one)."""


def scenario_batches(n: int, max_tasks: int = MAX_TASKS) -> list[list[int]]:
    """Scenario indices 0..n-1 split into at most ``max_tasks`` contiguous batches."""
    if n <= 0:
        return []
    size = max(1, math.ceil(n / max_tasks))
    return [list(range(i, min(n, i + size))) for i in range(0, n, size)]


def plan_task_id(assessment_id: int, token: str) -> str:
    return f"loopcheck-{assessment_id}-{token}-plan"


def batch_task_id(assessment_id: int, token: str, batch: int) -> str:
    return f"loopcheck-{assessment_id}-{token}-b{batch}"


def summary_task_id(assessment_id: int, token: str) -> str:
    return f"loopcheck-{assessment_id}-{token}-summary"


def start(assessment: Assessment, *, resume: bool = False) -> Assessment:
    """Queue a run of ``assessment``; with ``resume`` the scenarios already stored are kept.

    The plan task is sent once the transaction commits (so a worker always finds the row).
    Raises WorkflowError when the assessment is already running.
    """
    with transaction.atomic():
        locked = Assessment.objects.select_for_update().get(pk=assessment.pk)
        if locked.status in ACTIVE_STATUSES:
            raise WorkflowError(f"assessment {locked.pk} is already {locked.status}")
        if not resume:
            ScenarioResult.objects.filter(assessment=locked).delete()
            locked.summary = None
            signals.run_reset.send(Assessment, assessment=locked)
        locked.run_token = uuid.uuid4().hex
        locked.status = Status.QUEUED
        locked.error = None
        locked.queued_at = timezone.now()
        locked.started_at = None
        locked.finished_at = None
        locked.save()
        token, pk = locked.run_token, locked.pk
        transaction.on_commit(lambda: _send_plan(pk, token))
    locked.refresh_from_db(fields=["status", "error"])
    return locked


def _send_plan(pk: int, token: str) -> None:
    """Queue the plan task; when the broker cannot take it, the run fails with that reason
    (and can be resumed) instead of staying queued."""
    try:
        sending.plan(pk, token).apply_async(task_id=plan_task_id(pk, token))
    except Exception as exc:  # noqa: BLE001 - kombu's and redis's connection errors differ
        log.warning("could not queue assessment %s", pk, exc_info=True)
        error = {
            "code": "broker_unavailable",
            "message": f"the task queue cannot be reached ({type(exc).__name__}: {exc}); "
            "start it again once the queue is back",
        }
        Assessment.objects.filter(pk=pk, run_token=token, status=Status.QUEUED).update(
            status=Status.FAILED, error=error, finished_at=timezone.now()
        )


def cancel(assessment: Assessment) -> bool:
    """Stop a queued or running assessment: mark it cancelled and revoke its pending tasks.

    Scenarios already stored stay; a scenario in flight finishes and is stored, the rest do
    not start (each task checks the status before every scenario). Returns False when there
    was nothing to cancel.
    """
    with transaction.atomic():
        locked = Assessment.objects.select_for_update().get(pk=assessment.pk)
        if locked.status not in ACTIVE_STATUSES:
            return False
        locked.status = Status.CANCELLED
        locked.finished_at = timezone.now()
        locked.save(update_fields=["status", "finished_at"])
        token, pk, n = locked.run_token, locked.pk, locked.n_scenarios
        signals.run_cancelled.send(Assessment, assessment=locked)
    ids = [plan_task_id(pk, token), summary_task_id(pk, token)]
    ids += [batch_task_id(pk, token, j) for j in range(len(scenario_batches(n)))]
    try:
        sending.revoke(ids)
    except Exception:  # noqa: BLE001 - the status check in each task stops the run anyway
        log.warning("could not broadcast the revocation of assessment %s", pk, exc_info=True)
    return True


def clone(assessment: Assessment, *, user) -> Assessment:
    """A new draft with the same config and system model, to run again with changes."""
    return Assessment.objects.create(
        site=assessment.site,
        name=f"{assessment.name} (copy)",
        system_model=assessment.system_model,
        config=assessment.config,
        created_by=user,
        cloned_from=assessment,
    )


def store_scenario(assessment_id: int, result: dict, *, duration_s: float | None = None) -> None:
    """Write one scenario result; writing the same index again replaces it (idempotent)."""
    runs = timeseries.trajectories_of(result)
    reference = dict(result.get("reference") or {})
    kpi_reference = reference.pop("kpis", None) or {}
    reference.pop("trajectory", None)
    row = ScenarioResult(
        assessment_id=assessment_id,
        index=int(result["index"]),
        parameters=result.get("parameters") or {},
        status=result.get("status") or "failed",
        error=result.get("error"),
        warnings=result.get("warnings") or [],
        eta=result.get("eta"),
        feasible=result.get("feasible"),
        infeasible_reason=result.get("infeasible_reason") or "",
        start=result.get("start"),
        kpi_tested=((result.get("tested") or {}).get("kpis")) or {},
        kpi_reference=kpi_reference,
        reference=reference,
        timeseries=timeseries.pack(runs),
        preview=timeseries.pack_preview(runs),
        duration_s=duration_s,
        created_at=timezone.now(),
    )
    fields = [
        "parameters",
        "status",
        "error",
        "warnings",
        "eta",
        "feasible",
        "infeasible_reason",
        "start",
        "kpi_tested",
        "kpi_reference",
        "reference",
        "timeseries",
        "preview",
        "duration_s",
        "created_at",
    ]
    ScenarioResult.objects.bulk_create(
        [row], update_conflicts=True, unique_fields=["assessment", "index"], update_fields=fields
    )


def store_suggested_runs(assessment_id: int, scenarios: list[dict]) -> None:
    """Add the recommended suggestion's run that the summary kept in ``scenarios`` (each one's
    "suggested" trajectory) to the stored time series and their preview."""
    for s in scenarios:
        trajectory = (s.get("suggested") or {}).get("trajectory")
        if trajectory is None:
            continue
        rows = ScenarioResult.objects.filter(assessment_id=assessment_id, index=int(s["index"]))
        row = rows.first()
        if row is None:
            continue
        runs = timeseries.as_lists(timeseries.unpack(row.timeseries))
        runs["suggested"] = trajectory
        rows.update(timeseries=timeseries.pack(runs), preview=timeseries.pack_preview(runs))


def store_cross_check(assessment_id: int, scenarios: list[dict]) -> None:
    """Write back what the summary's cross-check changed in ``scenarios``: every reference's
    ``cross_checked``/``beaten_by``; for a reference it replaced (it carries its new optimal
    run), the reference, its KPIs, eta and the reference time series too."""
    for s in scenarios:
        reference = dict(s.get("reference") or {})
        if "cross_checked" not in reference:
            continue
        kpis = reference.pop("kpis", None) or {}
        trajectory = reference.pop("trajectory", None)
        rows = ScenarioResult.objects.filter(assessment_id=assessment_id, index=int(s["index"]))
        if trajectory is None:
            rows.update(reference=reference)
            continue
        row = rows.first()
        if row is None:
            continue
        runs = timeseries.as_lists(timeseries.unpack(row.timeseries))
        runs["reference"] = trajectory
        rows.update(
            reference=reference,
            kpi_reference=kpis,
            eta=s.get("eta"),
            timeseries=timeseries.pack(runs),
            preview=timeseries.pack_preview(runs),
        )
