"""Celery tasks: thin wrappers that load ids, call one pipeline function and store its output.

plan_assessment -> chord(run_scenarios per batch) -> summarize_assessment. A run that another
app takes over when it is planned (signals.run_planned: the live sessions of an external
controller, webapp.live) sends its own tasks instead. Tasks are
acknowledged late and their writes are idempotent, so a task of a killed worker runs again and
only redoes the scenario that was in flight.

The arrows run one way: these task bodies call workflow (storing), watchdog (leases) and the
engine; workflow and the watchdog send the tasks by name through ``sending`` and never import
this module.
"""

from __future__ import annotations

import logging
import time

from celery import chord, shared_task
from celery.exceptions import SoftTimeLimitExceeded
from celery.signals import worker_process_shutdown
from django.conf import settings
from django.db import InterfaceError, OperationalError
from django.utils import timezone

from assessment import contract, pipeline
from assessment.errors import LoopcheckError
from assessment.loop import sandbox
from assessment.loop.sandbox import Cancelled, SandboxError
from webapp.assessments import (
    blobs,
    fanout,
    results,
    sending,
    signals,
    sources,
    summary_progress,
    watchdog,
    workflow,
)
from webapp.assessments.models import Assessment, ScenarioResult, Status
from webapp.assessments.results import light_rows, scenario_dict

log = logging.getLogger("webapp.tasks")

_DB_ERRORS = (OperationalError, InterfaceError)
_RETRY = {
    "autoretry_for": _DB_ERRORS,
    "retry_backoff": 1,
    "retry_backoff_max": 30,
    "max_retries": 10,
}


def _current(assessment_id: int, token: str, fields: tuple[str, ...] = ()) -> Assessment | None:
    """The assessment if ``token`` is still its run and it is not cancelled, else None."""
    qs = Assessment.objects.filter(pk=assessment_id)
    if fields:
        qs = qs.only("status", "run_token", *fields)
    a = qs.first()
    if (
        a is None
        or a.run_token != token
        or a.status in (Status.CANCELLED, Status.DONE, Status.FAILED)
    ):
        return None
    return a


def _fail(assessment_id: int, token: str, error: dict) -> None:
    Assessment.objects.filter(pk=assessment_id, run_token=token).exclude(
        status=Status.CANCELLED
    ).update(status=Status.FAILED, error=error, finished_at=timezone.now())


@shared_task(bind=True, acks_late=True, ignore_result=True, **_RETRY)
def plan_assessment(self, assessment_id: int, token: str) -> int:
    """Draw the scenarios, store the plan and send the chord of scenario batches."""
    a = _current(assessment_id, token)
    if a is None:
        return 0
    try:
        plan = pipeline.plan(sources.engine_config_of(a))
    except LoopcheckError as exc:
        _fail(assessment_id, token, exc.to_dict())
        return 0
    n = len(plan["scenarios"])
    updated = Assessment.objects.filter(
        pk=assessment_id, run_token=token, status=Status.QUEUED
    ).update(
        status=Status.RUNNING,
        resolved_config=plan["config"],
        plan=plan["scenarios"],
        parameter_names=plan["parameter_names"],
        n_scenarios=n,
        seed=plan.get("seed"),
        version=plan.get("version") or "",
        fmu_sha256=plan.get("fmu_sha256") or "",
        started_at=timezone.now(),
    )
    if not updated:  # cancelled meanwhile, or this plan message was delivered twice
        return 0
    taken = signals.taken_over(assessment_id, token, plan["config"])
    if taken is not None:  # e.g. live sessions for the tested runs (webapp.live)
        return taken
    batches = workflow.scenario_batches(n)
    watchdog.plant(assessment_id, token, batches)
    header = [
        run_scenarios.si(assessment_id, token, batch).set(
            task_id=workflow.batch_task_id(assessment_id, token, j)
        )
        for j, batch in enumerate(batches)
    ]
    callback = summarize_assessment.si(assessment_id, token).set(
        task_id=workflow.summary_task_id(assessment_id, token)
    )
    chord(header)(callback)
    return n


#: Backstop limits of a batch task (s): each simulation is bounded by its sandbox (no progress
#: for LOOPCHECK_SANDBOX_STALL_S, CPU time per scenario), so these catch only what runs outside
#: it (a database that blocks). The soft limit stores the batch's remaining scenarios as failed
#: with the reason; the hard limit, a minute later, ends the process.
BATCH_SOFT_LIMIT_S = settings.BATCH_TIME_LIMIT_S


@shared_task(
    bind=True,
    acks_late=True,
    soft_time_limit=BATCH_SOFT_LIMIT_S,
    time_limit=BATCH_SOFT_LIMIT_S + 60,
    **_RETRY,
)
def run_scenarios(self, assessment_id: int, token: str, indices: list[int]) -> int:
    """Run and store each scenario of ``indices`` that is not stored yet; returns how many ran.

    Each scenario runs in this process's sandbox (a supervised child process): a crash, a hang
    or runaway memory fails that scenario with the reason, and the worker goes on. The batch's
    lease (watchdog) tells which scenario is in flight; one in flight when this task was lost
    twice is failed instead of run again."""
    a = _current(assessment_id, token, ("resolved_config", "plan"))
    if a is None:
        return 0
    held = watchdog.take(assessment_id, token, indices)
    if held is None:
        return 0  # another delivery of this batch runs it
    done = _stored(assessment_id, indices)
    ran = 0
    config = blobs.localize(a.resolved_config, a)  # the uploaded FMU as this host has it

    def stop() -> bool:
        held.beat()
        return _current(assessment_id, token) is None

    try:
        for index in (i for i in indices if i not in done):
            if ran and _current(assessment_id, token) is None:
                break  # cancelled while this batch ran
            scenario = a.plan[index]
            if index == held.lost:
                error = watchdog.lost_twice_error()
                workflow.store_scenario(assessment_id, _failed_result(scenario, error))
                continue
            held.running(index)
            t0 = time.perf_counter()
            result = _run_one(assessment_id, config, scenario, stop)
            if result is None:
                break  # cancelled while this scenario ran
            workflow.store_scenario(assessment_id, result, duration_s=time.perf_counter() - t0)
            ran += 1
    except SoftTimeLimitExceeded:
        _fail_rest(assessment_id, a.plan, indices)
    held.finish()
    return ran


def _run_one(assessment_id: int, config: dict, scenario: dict, stop) -> dict | None:
    """One scenario in this process's sandbox: its result, a failed result with the reason
    when it cannot run, None when the run was cancelled meanwhile."""
    try:
        return _sandbox().call(pipeline.run_scenario, config, scenario, should_stop=stop)
    except Cancelled:
        return None
    except SandboxError as exc:
        return _failed_result(scenario, exc.to_dict())
    except Exception as exc:  # noqa: BLE001 - one broken scenario must not stop the others
        log.exception("scenario %s of assessment %s raised", scenario["index"], assessment_id)
        return _failed_result(
            scenario, {"code": "internal_error", "message": f"{type(exc).__name__}: {exc}"}
        )


def _stored(assessment_id: int, indices: list[int]) -> set[int]:
    """The scenarios of ``indices`` whose result is stored."""
    return set(
        ScenarioResult.objects.filter(assessment_id=assessment_id, index__in=indices).values_list(
            "index", flat=True
        )
    )


def _fail_rest(assessment_id: int, plan: list[dict], indices: list[int]) -> None:
    """Store the scenarios of ``indices`` not stored yet as failed: the task's time was up."""
    stored = _stored(assessment_id, indices)
    error = {
        "code": "time_limit",
        "message": f"the task ran longer than its time limit of {BATCH_SOFT_LIMIT_S:g} s",
    }
    for index in indices:
        if index not in stored:
            workflow.store_scenario(assessment_id, _failed_result(plan[index], error))


def _sandbox():
    """This worker process's sandbox (one supervised simulation process, kept across tasks)."""
    return sandbox.shared()


@worker_process_shutdown.connect
def _close_sandbox(**_) -> None:
    """A pool process that exits ends its sandbox and reaps it."""
    sandbox.close_shared()


def _failed_result(scenario: dict, error: dict) -> dict:
    return contract.failed_result(scenario, error)


@shared_task(bind=True, acks_late=True, ignore_result=True, **_RETRY)
def summarize_assessment(self, assessment_id: int, token: str) -> bool:
    """Summarize once every scenario is stored (waits for a redelivered one), then clean up."""
    a = _current(assessment_id, token, ("resolved_config", "n_scenarios"))
    if a is None:
        return False
    n_done = ScenarioResult.objects.filter(assessment_id=assessment_id).count()
    if n_done < a.n_scenarios:
        # The chord fired although a scenario is missing (a redelivered task counted twice):
        # wait for that scenario's own task to store it.
        raise self.retry(countdown=1.0, max_retries=3600)
    Assessment.objects.filter(pk=assessment_id, run_token=token, status=Status.RUNNING).update(
        status=Status.SUMMARIZING
    )
    scenarios = [scenario_dict(r) for r in light_rows(a)]
    try:
        # The suggestion's re-simulations run FMU code: in the sandbox too.
        config = blobs.localize(a.resolved_config, a)
        fan = _fan_out()
        summary = pipeline.summarize(
            config, scenarios, map_fn=summary_progress.tracked(fan, assessment_id, token)
        )
        log.info(
            "summary of assessment %s: %d batches in %d chunks, %d of them run by helpers",
            assessment_id,
            fan.stats["batches"],
            fan.stats["chunks"],
            fan.stats["chunks"] - fan.stats["chunks_here"],
        )
    except SandboxError as exc:
        summary = pipeline.summary_without_suggestion(a.resolved_config, scenarios, exc)
    except LoopcheckError as exc:
        _fail(assessment_id, token, exc.to_dict())
        return False
    workflow.store_cross_check(assessment_id, scenarios)
    workflow.store_suggested_runs(assessment_id, scenarios)
    if "acceptance" in a.resolved_config:  # judged on the stored runs, suggested ones too
        summary["acceptance"] = results.acceptance_of(a, summary=summary)
    Assessment.objects.filter(pk=assessment_id, run_token=token, status=Status.SUMMARIZING).update(
        status=Status.DONE, summary=summary, finished_at=timezone.now()
    )
    _forget_results(assessment_id, token, a.n_scenarios)
    return True


def _fan_out() -> fanout.FanOut:
    """The summary's map over the workers: this task's sandbox and helper tasks."""
    return fanout.FanOut(
        fanout.client(),
        _sandbox().map,
        lambda batch: sending.summary_chunk(batch).apply_async(),
        helpers=settings.SUMMARY_HELPERS,
    )


@shared_task(ignore_result=True)
def run_summary_chunk(batch: str) -> int:
    """Take and run chunks of a summary's batch in this worker's sandbox until none is left
    (webapp.assessments.fanout); a chunk its coordinator ran already is not there."""
    return fanout.take(fanout.client(), batch, _sandbox().map)


def _forget_results(assessment_id: int, token: str, n: int) -> None:
    """Drop the stored task results of this run (they would stay until they expire)."""
    sending.forget(
        [
            workflow.batch_task_id(assessment_id, token, j)
            for j in range(len(workflow.scenario_batches(n)))
        ]
    )
