"""Leases and the watchdog over a run's progress: lost tasks are sent again, or the run fails.

Each batch task of a run holds a lease (TaskLease): the scenario in flight and when the task
last showed progress (``beat`` every few seconds while a scenario runs, from the loop that
supervises the simulation process). Every worker's main process sweeps the leases every
``SWEEP_S`` seconds (:func:`start_thread`):

- a lease silent for ``LEASE_S`` seconds while a delivery held it: the worker was lost
  (killed, out of memory, its host gone). The batch is sent again; the scenario in flight runs
  again, and the ones stored stay. A killed worker so costs the scenario in flight plus at
  most LEASE_S + SWEEP_S seconds (one minute).
- batches not started while the queue is empty and no task of any run moved for LEASE_S
  seconds: the queued tasks were lost (a broker restarted without its data). Each is sent
  again.
- every scenario stored but no summary LEASE_S seconds later: the summary task was lost; it is
  sent again. The summary holds a lease of its own (the row at batch ``n_scenarios``, where no
  batch starts), renewed every BEAT_S by a thread of the process that runs it, whatever the
  run's state ("summarizing" too): a summary whose lease went silent (its worker killed) is
  sent again, and one lost ``MAX_RESENDS`` times fails the run with the reason. A run still
  queued LEASE_S seconds after its start while the queue is empty: its plan task was lost; it
  is sent again.
- a batch sent again ``MAX_RESENDS`` times and still lost: the run fails with that reason;
  Resume on its page runs what is missing.

A delivery of a batch whose lease is alive (another delivery runs it) does nothing, and a
scenario whose task was lost twice while running it is failed ("its worker was lost twice")
rather than run a third time: a scenario that kills its worker does not do so forever.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timedelta

from celery.signals import task_postrun, task_prerun, worker_ready
from django.conf import settings
from django.db import IntegrityError, close_old_connections, connection, transaction
from django.utils import timezone

from webapp.assessments import sending, workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status, TaskLease

log = logging.getLogger("webapp.watchdog")

#: A lease that did not move for this long (s) belongs to a lost task.
LEASE_S = settings.LEASE_S
#: How often each worker sweeps (s).
SWEEP_S = settings.SWEEP_S
#: A batch lost again after this many resends fails the run.
MAX_RESENDS = 3
#: A scenario in flight when its task was lost this many times is failed.
MAX_LOSSES = 2
#: Beats are written at most this often (s): several times per LEASE_S.
BEAT_S = min(5.0, LEASE_S / 4)


#: Sweeps of other apps' tasks, called on every pass with (now, idle=...) (e.g. the
#: calibrations' leases, registered by webapp.measured); each returns what it did.
ALSO: list[Callable[..., list[str]]] = []


def _silent_since(now: datetime | None = None) -> datetime:
    return (now or timezone.now()) - timedelta(seconds=LEASE_S)


def plant(assessment_id: int, token: str, batches: list[list[int]]) -> None:
    """One lease per batch when the run is planned (so lost queued tasks are noticed too)."""
    TaskLease.objects.bulk_create(
        [
            TaskLease(assessment_id=assessment_id, run_token=token, batch=b[0], indices=b)
            for b in batches
        ],
        ignore_conflicts=True,
    )


@dataclass
class Held:
    """A lease held by the delivery that runs its batch (``holder``)."""

    pk: int
    holder: str
    lost: int | None  # the scenario in flight when the task was lost MAX_LOSSES times
    beaten: float = 0.0

    def _mine(self):
        return TaskLease.objects.filter(pk=self.pk, holder=self.holder)

    def running(self, index: int) -> None:
        """``index`` is in flight from now on."""
        self._mine().exclude(current=index).update(losses=0)
        self._mine().update(current=index, beat_at=timezone.now())

    def beat(self) -> None:
        """Progress: the scenario in flight is still supervised (at most every BEAT_S s)."""
        now = time.monotonic()
        if now - self.beaten >= BEAT_S:
            self.beaten = now
            self._mine().update(beat_at=timezone.now())

    def finish(self) -> None:
        self._mine().update(done=True, current=None, holder="", beat_at=timezone.now())


def take(assessment_id: int, token: str, indices: list[int]) -> Held | None:
    """The lease of a batch for the delivery that starts it, or None when another delivery
    holds it and is alive (this one is a duplicate and does nothing)."""
    holder = uuid.uuid4().hex
    with transaction.atomic():
        lease, _ = TaskLease.objects.select_for_update().get_or_create(
            assessment_id=assessment_id,
            run_token=token,
            batch=indices[0],
            defaults={"indices": indices},
        )
        if lease.holder and lease.beat_at >= _silent_since():
            return None
        if lease.current is not None:  # the delivery before this one was lost mid-scenario
            lease.losses += 1
        lease.done, lease.holder, lease.beat_at = False, holder, timezone.now()
        lease.save(update_fields=["losses", "done", "holder", "beat_at"])
    lost = lease.current if lease.current is not None and lease.losses >= MAX_LOSSES else None
    return Held(pk=lease.pk, holder=holder, lost=lost)


def lost_twice_error(losses: int = MAX_LOSSES) -> dict:
    return {
        "code": "worker_lost",
        "message": f"the worker running this scenario was lost {losses} times (killed, or "
        "out of memory): it is not run again",
    }


# --------------------------------------------------------------------------- the sweep


def sweep(now: datetime | None = None) -> list[str]:
    """One pass over the runs in flight (running or summarizing); returns what it did, one
    line per action."""
    now = now or timezone.now()
    silent = _silent_since(now)
    actions: list[str] = []
    active = Assessment.objects.filter(status__in=(Status.RUNNING, Status.SUMMARIZING)).only(
        "pk", "run_token", "n_scenarios", "status"
    )
    waiting = Assessment.objects.filter(status=Status.QUEUED, queued_at__lt=silent)
    # Tasks not started are lost only when the queue is empty and no task of any run moves:
    # queued behind other work, or waiting for a worker to restart, is no loss.
    busy = TaskLease.objects.filter(done=False, current__isnull=False, beat_at__gte=silent).exists()
    idle = not busy and sending.queue_length() == 0
    for other in ALSO:
        actions += other(now, idle=idle)
    if not active.exists() and not waiting.exists():
        return actions
    if idle:
        actions += [_plan_lost(a, now) for a in waiting]
    for a in active:
        mine = TaskLease.objects.filter(assessment=a, run_token=a.run_token)
        leases = list(mine.filter(done=False, batch__lt=a.n_scenarios))
        if not leases:
            summary = mine.filter(batch=a.n_scenarios).first()
            actions += _summary_lost(a, summary, silent, now)
            continue
        for lease in leases:
            if lease.beat_at >= silent:
                continue
            held = bool(lease.holder) or lease.current is not None
            if held or idle:
                actions.append(_resend(a, lease, now, count=held))
    return [x for x in actions if x]


def _plan_lost(a: Assessment, now: datetime) -> str:
    """A run queued for LEASE_S while the queue is empty: its plan task was lost; send it
    again (the plan task does nothing for a run that is no longer queued)."""
    if not Assessment.objects.filter(pk=a.pk, queued_at=a.queued_at).update(queued_at=now):
        return ""  # another worker's sweep took it
    sending.plan(a.pk, a.run_token).apply_async(
        task_id=workflow.plan_task_id(a.pk, a.run_token) + f"-{int(now.timestamp())}",
    )
    return f"assessment {a.pk}: plan sent again"


def _summary_lost(
    a: Assessment, summary: TaskLease | None, silent: datetime, now: datetime
) -> list[str]:
    """Every batch is over: send the summary again when its lease went silent (its worker
    lost), or when it never started LEASE_S after the last batch moved (its message lost)."""
    if ScenarioResult.objects.filter(assessment=a).count() < a.n_scenarios:
        return []
    if summary is None:
        last = (
            TaskLease.objects.filter(assessment=a, run_token=a.run_token)
            .order_by("-beat_at")
            .values_list("beat_at", flat=True)
            .first()
        )
        if last is None or last >= silent:
            return []
        try:
            with transaction.atomic():
                TaskLease.objects.create(
                    assessment=a, run_token=a.run_token, batch=a.n_scenarios, resent=1, beat_at=now
                )
        except IntegrityError:
            return []  # another worker's sweep took it
    else:
        if summary.done or summary.beat_at >= silent:
            return []
        if summary.resent >= MAX_RESENDS:
            return [fail_lost(a, "the summary", summary.resent + 1, now)]
        updated = TaskLease.objects.filter(pk=summary.pk, beat_at=summary.beat_at).update(
            resent=summary.resent + 1, beat_at=now, holder=""
        )
        if not updated:  # another worker's sweep took it
            return []
    sending.summary(a.pk, a.run_token).apply_async(
        task_id=workflow.summary_task_id(a.pk, a.run_token) + f"-{int(now.timestamp())}"
    )
    return [f"assessment {a.pk}: summary sent again"]


def fail_lost(a: Assessment, what: str, times: int, now: datetime) -> str:
    """Fail a run whose task of ``what`` was lost ``times`` times, with that reason."""
    error = {
        "code": "tasks_lost",
        "message": f"the task of {what} was lost {times} times (no worker finished it: workers "
        "stopped or killed?); Resume runs what is missing",
    }
    Assessment.objects.filter(pk=a.pk, run_token=a.run_token, status=a.status).update(
        status=Status.FAILED, error=error, finished_at=now
    )
    return f"assessment {a.pk}: failed, {what} lost"


def _resend(a: Assessment, lease: TaskLease, now: datetime, *, count: bool) -> str:
    """Send a lost batch again; ``count``: a delivery held it (the resends of a batch lost
    from the queue before any worker took it are not counted)."""
    span = f"scenarios {lease.indices[0]}-{lease.indices[-1]}"
    if len(lease.indices) == 1:
        span = f"scenario {lease.indices[0]}"
    if count and lease.resent >= MAX_RESENDS:
        return fail_lost(a, span, lease.resent + 1, now)
    # The lost delivery no longer holds it; the next sweep waits LEASE_S from now.
    updated = TaskLease.objects.filter(pk=lease.pk, beat_at=lease.beat_at).update(
        resent=lease.resent + int(count), beat_at=now, holder=""
    )
    if not updated:  # another worker's sweep took it
        return ""
    sending.batch(a.pk, a.run_token, lease.indices).apply_async()
    return f"assessment {a.pk}: {span} sent again"


# --------------------------------------------------------------------------- renewed leases

#: The tasks whose lease a thread of the process that runs them renews every BEAT_S: their
#: lease goes silent when that process dies, not while it works without a progress hook.
#: Each takes (assessment_id, token) first and holds the run's summary lease; other apps add
#: theirs (the live runs' finish, which summarizes).
RENEWED = [sending.SUMMARY]
_renewals: dict[str, tuple[threading.Event, int, str]] = {}


@task_prerun.connect
def _hold(task_id: str | None = None, task=None, args=None, **_) -> None:
    """A summary starts: hold its lease and renew it until the task returns."""
    if task is None or task.name not in RENEWED or not args:
        return
    assessment_id, token = args[0], args[1]
    n = Assessment.objects.filter(pk=assessment_id).values_list("n_scenarios", flat=True).first()
    if n is None:
        return
    holder = uuid.uuid4().hex
    lease, _ = TaskLease.objects.update_or_create(
        assessment_id=assessment_id,
        run_token=token,
        batch=n,
        defaults={"holder": holder, "beat_at": timezone.now(), "done": False},
        create_defaults={"holder": holder, "indices": []},
    )
    stop = threading.Event()
    _renewals[task_id] = (stop, lease.pk, holder)
    threading.Thread(
        target=_renew, args=(lease.pk, holder, stop), name="loopcheck-lease", daemon=True
    ).start()


def _renew(pk: int, holder: str, stop: threading.Event) -> None:
    try:
        while not stop.wait(BEAT_S):
            try:
                TaskLease.objects.filter(pk=pk, holder=holder).update(beat_at=timezone.now())
            except Exception:  # noqa: BLE001 - a busy database: the next beat tries again
                log.debug("could not renew lease %s", pk, exc_info=True)
    finally:
        connection.close()


@task_postrun.connect
def _release(task_id: str | None = None, state: str | None = None, **_) -> None:
    """The task returned: stop renewing; its lease is done unless the task is retried."""
    held = _renewals.pop(task_id, None)
    if held is None:
        return
    stop, pk, holder = held
    stop.set()
    done = state != "RETRY"
    TaskLease.objects.filter(pk=pk, holder=holder).update(
        done=done, holder="", beat_at=timezone.now()
    )


def _loop(stop: threading.Event) -> None:
    while not stop.wait(SWEEP_S):
        try:
            for action in sweep():
                log.warning("watchdog: %s", action)
        except Exception:  # noqa: BLE001 - the next sweep tries again
            log.exception("watchdog sweep failed")
        finally:
            close_old_connections()


def start_thread() -> threading.Event:
    """Sweep every SWEEP_S seconds in a daemon thread; set the returned event to stop it."""
    stop = threading.Event()
    threading.Thread(target=_loop, args=(stop,), name="loopcheck-watchdog", daemon=True).start()
    return stop


@worker_ready.connect
def _start_when_ready(**_) -> None:
    """Each worker's main process sweeps the leases of running runs: tasks of a lost worker or
    a lost queue are sent again (connected when the app's ready() imports this module)."""
    start_thread()
