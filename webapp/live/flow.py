"""The run of an assessment whose controller is external: live sessions beside the references.

After ``plan``, each scenario gets a :class:`LiveSession` (its own token) whose tested run a
worker task drives through the channel store (``store``), while the reference
optimisations of the same scenarios run as separate tasks. Each half is kept as a
:class:`ScenarioPart`; whichever finishes second combines them (``pipeline.combine``) into the
scenario result. When every task of the run is over, ``finish`` writes a failed result (with the
session's reason) for each scenario whose session did not end well and summarizes.

A session that timed out, failed or was cancelled can be resumed (a new attempt replays the
outputs received so far and continues where it stopped) or restarted (from step 0); its
reference is kept, and the assessment is summarized again when the session ends.

The tested run of a session drives FMU code, so it runs in a supervised child process
(``assessment.loop.sandbox``) like the scenarios of other runs: a crash, a hang or runaway memory
ends that session failed with the reason, and the worker goes on. Sending the tasks is
``launch``'s part; this module keeps the database and the store in step.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import secrets
import time
import uuid
import zlib
from collections.abc import Iterable, Sequence
from typing import NamedTuple

from django.conf import settings
from django.db import transaction
from django.utils import timezone

from assessment import contract
from assessment.loop import live
from webapp.assessments import blobs, workflow
from webapp.assessments.models import ACTIVE_STATUSES, Assessment, ScenarioResult, Status
from webapp.live import bacnet
from webapp.live import store as livestore
from webapp.live.models import LIVE_ACTIVE, LiveSession, LiveState, ScenarioPart

log = logging.getLogger("webapp.live")

TESTED, REFERENCE = "tested", "reference"


class LiveFlowError(Exception):
    """An action the session's state does not allow (e.g. resuming a running session)."""


def is_external(config: dict | None) -> bool:
    """Whether a run's tested runs are live sessions: a controller over HTTP or BACnet."""
    controller = (config or {}).get("controller") or {}
    return isinstance(controller, dict) and controller.get("type") in live.LIVE_TYPES


def is_bacnet(config: dict | None) -> bool:
    controller = (config or {}).get("controller") or {}
    return isinstance(controller, dict) and controller.get("type") == "bacnet"


def new_token() -> str:
    # Hex, not url-safe base64: a token that starts with "-" reads as an option on a command
    # line (``python -m assessment.loop.client --token ...``).
    return secrets.token_hex(24)


# --------------------------------------------------------------------------- parts


def pack(value) -> bytes:
    return zlib.compress(json.dumps(value, allow_nan=False).encode(), 6)


def unpack(blob) -> object:
    return json.loads(zlib.decompress(bytes(blob)))


def store_part(assessment_id: int, index: int, kind: str, part: dict) -> None:
    """Keep one half of a scenario (idempotent: the same index and kind again replaces it)."""
    ScenarioPart.objects.bulk_create(
        [ScenarioPart(assessment_id=assessment_id, index=index, kind=kind, data=pack(part))],
        update_conflicts=True,
        unique_fields=["assessment", "index", "kind"],
        update_fields=["data", "created_at"],
    )


def parts_of(assessment_id: int, index: int) -> dict[str, dict]:
    rows = ScenarioPart.objects.filter(assessment_id=assessment_id, index=index)
    return {p.kind: unpack(p.data) for p in rows}


def try_combine(assessment: Assessment, index: int) -> bool:
    """Store the scenario result once both halves are there; True when stored."""
    from assessment import pipeline  # FMU code: in workers only

    parts = parts_of(assessment.pk, index)
    if TESTED not in parts or REFERENCE not in parts:
        return False
    result = pipeline.combine(assessment.resolved_config, parts[TESTED], parts[REFERENCE])
    workflow.store_scenario(assessment.pk, result)
    return True


def trajectory_rows(session: LiveSession) -> list[list]:
    """The finished exchanges of the session's last attempt: the database copy, else the
    store's (a worker lost in the middle never wrote the database copy)."""
    if session.trajectory:
        return list(unpack(session.trajectory))
    return livestore.store().rows(session.pk)


# --------------------------------------------------------------------------- the run


def plan_sessions(assessment: Assessment) -> tuple[list[LiveSession], list[int]]:
    """Create the sessions of a planned external assessment: the sessions to run and the
    scenarios whose reference is to be optimised. Scenarios already stored (a resume) are
    skipped; the session of every other scenario is run again, resumed where it stopped
    unless it was done."""
    n = assessment.n_scenarios
    results = ScenarioResult.objects.filter(assessment=assessment)
    stored = set(results.filter(status="ok").values_list("index", flat=True))
    results.exclude(index__in=stored).delete()
    have_reference = set()
    for part in ScenarioPart.objects.filter(assessment=assessment, kind=REFERENCE):
        if part.index not in stored and unpack(part.data).get("status") != "ok":
            part.delete()  # a failed optimisation is tried again
        else:
            have_reference.add(part.index)
    tested = set(
        ScenarioPart.objects.filter(assessment=assessment, kind=TESTED).values_list(
            "index", flat=True
        )
    )
    existing = {s.index: s for s in LiveSession.objects.filter(assessment=assessment)}
    todo = [i for i in range(n) if i not in stored]
    references = [i for i in todo if i not in have_reference]
    to_run: list[LiveSession] = []
    with transaction.atomic():  # a client listing the sessions sees all of them or none
        for index in todo:
            s = existing.get(index)
            if s is not None and s.state == LiveState.DONE and index in tested:
                continue  # its tested run is kept; only the reference is missing
            to_run.append(_queue_session(assessment, index, s))
    for s in to_run:
        livestore.store().prepare(s.pk, s.attempt, s.token, clear=s.step == 0)
    return to_run, references


def _queue_session(assessment: Assessment, index: int, s: LiveSession | None) -> LiveSession:
    """A new session for scenario ``index``, or the next attempt of ``s`` (resumed where it
    stopped, or from step 0 if it was done)."""
    if s is None:
        return LiveSession.objects.create(
            assessment=assessment, index=index, token=new_token(), state=LiveState.QUEUED
        )
    if s.state == LiveState.DONE:
        s.trajectory, s.step = None, 0
    s.attempt += 1
    s.state, s.error, s.finished_at = LiveState.QUEUED, None, None
    s.save()
    ScenarioPart.objects.filter(assessment=assessment, index=index, kind=TESTED).delete()
    return s


def run_session(assessment: Assessment, session_id: int, attempt: int) -> live.LiveOutcome | None:
    """Drive one attempt of a session (the worker task's body) in a sandbox of its own; None
    when the attempt is no longer the session's current one or was cancelled before it
    started. An FMU that crashes, hangs or exceeds a limit fails the attempt with the reason."""
    from assessment.loop import sandbox  # FMU code: in workers only

    if is_bacnet(assessment.resolved_config) and not _claim_device(assessment, session_id, attempt):
        return None
    started = LiveSession.objects.filter(
        pk=session_id, attempt=attempt, state=LiveState.QUEUED
    ).update(state=LiveState.RUNNING, started_at=timezone.now())
    if not started:
        return None
    session = LiveSession.objects.get(pk=session_id)
    replay: list[float] = []
    if session.trajectory or session.step:
        replay = [float(row[4]) for row in trajectory_rows(session)]
    scenario = assessment.plan[session.index]
    config = blobs.localize(assessment.resolved_config, assessment)  # this host's FMU copy
    store = livestore.store()
    # This process holds the lease while it supervises the loop (the loop renews it too):
    # it lapses LEASE_S after both are gone, and the watchdog then ends the session.
    store.renew(session_id, attempt, create=True)
    # The loop in the child talks to the store itself, so this sandbox keeps the network.
    box = sandbox.Sandbox(dataclasses.replace(sandbox.Limits.from_env(), network=True))
    try:
        args = (config, scenario, session.pk, attempt, replay, settings.REDIS_URL)
        outcome, info = box.call(drive, *args, should_stop=_renewing(store, session_id, attempt))
    except sandbox.SandboxError as exc:
        outcome, info = _abandoned(session, attempt, exc.to_dict()), None
    finally:
        box.close()
        if is_bacnet(config):
            livestore.store().release(bacnet.endpoint_key(config), f"{session_id}:{attempt}")
    info = info or session.info
    LiveSession.objects.filter(pk=session_id, attempt=attempt).update(
        state=outcome.state,
        step=outcome.step,
        n_steps=(info or {}).get("n_steps", session.n_steps),
        error=outcome.error,
        info=info,
        trajectory=pack([row.to_list() for row in outcome.rows]),
        finished_at=timezone.now(),
    )
    if outcome.state == live.DONE:
        store_part(assessment.pk, session.index, TESTED, outcome.tested)
        try_combine(assessment, session.index)
    return outcome


def _claim_device(assessment: Assessment, session_id: int, attempt: int) -> bool:
    """Wait (queued) until this attempt holds its BACnet device's endpoint: one session at a
    time per address and port. False when the attempt stopped waiting (cancelled, replaced)."""

    def still_wanted() -> bool:
        return LiveSession.objects.filter(
            pk=session_id, attempt=attempt, state=LiveState.QUEUED
        ).exists()

    owner = f"{session_id}:{attempt}"
    return bacnet.claim_endpoint(livestore.store(), assessment.resolved_config, owner, still_wanted)


def _renewing(store: livestore.LiveStore, sid: int, attempt: int):
    """A sandbox's ``should_stop``, asked every 2 s while the loop runs: renews the lease of
    the session's loop, never stops it."""

    def renew() -> bool:
        try:
            store.renew(sid, attempt)
        except Exception:  # noqa: BLE001 - the loop renews it too; the next ask tries again
            log.debug("could not renew the lease of session %s", sid, exc_info=True)
        return False

    return renew


def drive(
    config: dict, scenario: dict, sid: int, attempt: int, replay: Sequence[float], where: str
) -> tuple[live.LiveOutcome, dict | None]:
    """The tested run of attempt ``attempt`` of session ``sid`` over the store at ``where``
    (runs in the sandbox's child); the outcome and the session's facts. A BACnet controller's
    session runs on the plant's BACnet device, mirrored into the store."""
    channel = livestore.StoreChannel(livestore.store_for(where), sid, attempt)
    if is_bacnet(config):
        outcome = bacnet.drive(config, scenario, channel, replay)
    else:
        outcome = live.run_live(config, scenario, channel, replay=replay, sleep=_pace)
    return outcome, channel.info.to_dict() if channel.info is not None else None


def _pace(seconds: float) -> None:
    """Sleep for wall-clock pacing in parts, telling the sandbox that the loop is alive."""
    from assessment.loop import sandbox  # FMU code: in workers only

    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        time.sleep(min(left, livestore.CHUNK_S))
        sandbox.beat()


def _abandoned(session: LiveSession, attempt: int, error: dict) -> live.LiveOutcome:
    """The outcome of an attempt whose sandbox died: failed with ``error``, the rows the
    store holds, and the store told (a controller waiting on its step gets the reason)."""
    store = livestore.store()
    store.abandon(session.pk, attempt, error)
    rows = [live.Row.from_list(r) for r in store.rows(session.pk)]
    tested = {"status": "failed", "error": error}
    return live.LiveOutcome(live.FAILED, len(rows), error, tested, rows)


def run_references(assessment: Assessment, indices: Iterable[int]) -> int:
    """Optimise and keep the reference of each scenario of ``indices`` not kept yet."""
    from assessment import pipeline  # FMU code: in workers only
    from assessment.loop import sandbox  # FMU code: in workers only

    done = set(
        ScenarioPart.objects.filter(
            assessment=assessment, kind=REFERENCE, index__in=list(indices)
        ).values_list("index", flat=True)
    )
    ran = 0
    store = livestore.store()

    def hold() -> bool:  # asked every 2 s while a reference is optimised
        store.hold_references(assessment.pk)
        return False

    for index in indices:
        if index in done:
            continue
        hold()  # while it lasts, the watchdog does not finish the run without this reference
        config = blobs.localize(assessment.resolved_config, assessment)
        scenario = assessment.plan[index]
        try:  # FMU code: in this process's sandbox, like the scenarios of other runs
            part = sandbox.shared().call(pipeline.run_reference, config, scenario, should_stop=hold)
        except sandbox.SandboxError as exc:
            part = pipeline.failed_result(scenario, exc)
        store_part(assessment.pk, index, REFERENCE, part)
        try_combine(assessment, index)
        ran += 1
    return ran


def finish(assessment: Assessment) -> bool:
    """Once no session of the assessment is active: a failed result for each scenario whose
    session did not end well, and True (summarize now). False while a session still runs."""
    from assessment import pipeline  # FMU code: in workers only

    sessions = list(LiveSession.objects.filter(assessment=assessment))
    if any(s.state in LIVE_ACTIVE for s in sessions):
        return False
    stored = set(
        ScenarioResult.objects.filter(assessment=assessment).values_list("index", flat=True)
    )
    kept = set(
        ScenarioPart.objects.filter(assessment=assessment, kind=REFERENCE).values_list(
            "index", flat=True
        )
    )
    # A reference whose task was lost (its worker killed, a Redis restarted) is optimised
    # here, so that no scenario ends without its reference.
    run_references(assessment, [s.index for s in sessions if s.index not in stored | kept])
    for s in sessions:
        if s.index in stored or try_combine(assessment, s.index):
            continue
        scenario = assessment.plan[s.index]
        error = s.error or {"code": "live_incomplete", "message": f"the session is {s.state}"}
        tested = contract.failed_result(scenario, error)
        reference = parts_of(assessment.pk, s.index).get(REFERENCE)
        workflow.store_scenario(
            assessment.pk, pipeline.combine(assessment.resolved_config, tested, reference)
        )
    return True


# --------------------------------------------------------------------------- user actions


class Relaunch(NamedTuple):
    """What a restarted session needs sent: its attempt, under run ``token``, and its
    scenario's reference when none is kept."""

    session: LiveSession
    token: str
    references: list[int]


def restart(session: LiveSession, *, resume: bool) -> Relaunch:
    """A new attempt of an ended session: ``resume`` continues at the step where it stopped
    (the outputs so far are replayed), else it starts again from step 0. The scenario's result
    is withdrawn until the session ends again; the reference is kept. Raises LiveFlowError
    when the session is still active or the assessment is being summarized."""
    with transaction.atomic():
        a = Assessment.objects.select_for_update().get(pk=session.assessment_id)
        s = LiveSession.objects.select_for_update().get(pk=session.pk)
        state = status_of(s)["state"]  # a session whose worker was lost counts as failed
        if state in LIVE_ACTIVE:
            raise LiveFlowError(f"session {s.pk} is {state}; it can be resumed once it ended")
        if s.state in LIVE_ACTIVE:  # the worker was lost: record how it ended
            s.state, s.error = LiveState.FAILED, status_of(s)["error"]
        if a.status in (Status.SUMMARIZING, Status.QUEUED):
            raise LiveFlowError(f"the assessment is {a.status}; try again in a moment")
        if resume and state == LiveState.DONE:
            raise LiveFlowError("the session is done; restart it to run it again from step 0")
        s.attempt += 1
        s.state, s.error, s.finished_at = LiveState.QUEUED, None, None
        if not resume:
            s.trajectory, s.step = None, 0
        elif not s.trajectory:
            s.trajectory = pack(livestore.store().rows(s.pk))
        s.save()
        ScenarioResult.objects.filter(assessment=a, index=s.index).delete()
        ScenarioPart.objects.filter(assessment=a, index=s.index, kind=TESTED).delete()
        if a.status not in ACTIVE_STATUSES:
            a.run_token = uuid.uuid4().hex
            a.status = Status.RUNNING
            a.summary, a.error, a.finished_at = None, None, None
            a.save(update_fields=["run_token", "status", "summary", "error", "finished_at"])
        token = a.run_token
        need_reference = not ScenarioPart.objects.filter(
            assessment=a, index=s.index, kind=REFERENCE
        ).exists()
        livestore.store().prepare(s.pk, s.attempt, s.token, clear=not resume)
    return Relaunch(s, token, [s.index] if need_reference else [])


def cancel_sessions(assessment: Assessment) -> None:
    """Stop every active session of an assessment being cancelled (each ends as cancelled)."""
    store = livestore.store()
    for s in LiveSession.objects.filter(assessment=assessment, state__in=LIVE_ACTIVE):
        try:
            store.control(s.pk, "cancel")
        except Exception:  # noqa: BLE001 - the task's own status check stops it anyway
            log.warning("could not tell session %s to stop", s.pk, exc_info=True)
    LiveSession.objects.filter(assessment=assessment, state=LiveState.QUEUED).update(
        state=LiveState.CANCELLED,
        error={"code": live.CANCELLED_CODE, "message": "the assessment was cancelled"},
        finished_at=timezone.now(),
    )


def on_cancelled(sender, assessment: Assessment, **kwargs) -> None:
    """``run_cancelled``: the sessions of the cancelled run stop."""
    cancel_sessions(assessment)


def on_reset(sender, assessment: Assessment, **kwargs) -> None:
    """``run_reset``: a fresh start forgets the sessions of the runs before."""
    discard_all(assessment)


def discard_all(assessment: Assessment) -> None:
    """Forget the sessions and parts of an assessment (a fresh start or a deletion)."""
    forget_store(Assessment, assessment)
    LiveSession.objects.filter(assessment=assessment).delete()
    ScenarioPart.objects.filter(assessment=assessment).delete()


# --------------------------------------------------------------------------- what the API shows


def status_of(session: LiveSession, snapshot: dict | None = None) -> dict:
    """The session as the API and the pages show it: the store's live view while an attempt
    runs, else the database's. A running attempt whose worker is gone shows as failed."""
    if snapshot is None:
        snapshot = livestore.store().snapshot(session.pk)
    state, step, error = session.state, session.step, session.error
    info = session.info
    live_view = snapshot is not None and int(snapshot.get("attempt", 0)) == session.attempt
    if live_view and session.state in LIVE_ACTIVE:
        state = snapshot.get("state") or state
        step = int(snapshot.get("n_rows") or 0)
        if snapshot.get("info"):
            info = json.loads(snapshot["info"])
        if snapshot.get("error") and snapshot["error"] != "null":
            error = json.loads(snapshot["error"])
        if state in (live.WAITING, live.RUNNING) and not livestore.store().alive(session.pk):
            state = live.FAILED
            error = {
                "code": "live_worker_lost",
                "message": "the simulation of this session stopped (its worker was lost); "
                "resume the session to continue",
            }
    n_steps = (info or {}).get("n_steps") or session.n_steps or None
    return {
        "session": session.pk,
        "assessment": session.assessment_id,
        "scenario": session.index,
        "attempt": session.attempt,
        "state": state,
        "step": step,
        "n_steps": n_steps,
        "error": error,
        "info": info,
    }


def forget_store(sender, instance: Assessment, **kwargs) -> None:
    """Drop the channel store's keys or files of an assessment's sessions (pre_delete)."""
    store = livestore.store()
    for sid in LiveSession.objects.filter(assessment=instance).values_list("pk", flat=True):
        try:
            store.discard(sid)
        except Exception:  # noqa: BLE001 - stale keys expire by themselves
            log.debug("could not discard session %s", sid, exc_info=True)
