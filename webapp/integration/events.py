"""The events a site's webhook endpoints take, their bodies, and the scan that finds them.

``scan`` (Celery beat, every ``settings.WEBHOOK_SCAN_S``) looks at what ended since the
oldest active endpoint was made (at most ``LOOKBACK`` back): assessments done or failed, live
sessions ended, calibrations done, and, for sites with an endpoint for it, each loop's league
status against the one it had at the scan before. Each event becomes one delivery per endpoint
that takes it (made once: ``Delivery.key``), sent to a worker by task name. Reading the records
rather than hooking every place that ends a run finds them all, the watchdog's too.

A body is {"type", "timestamp", "data"} (the Standard Webhooks layout); ``data`` names the
loop by its identity (``identity.of_loop``) wherever the object belongs to one.
"""

from __future__ import annotations

import base64
import json
import secrets
from collections import defaultdict
from datetime import timedelta

from django.db import IntegrityError, transaction
from django.utils import timezone

from webapp.assessments.models import Assessment, Status
from webapp.celery import app
from webapp.integration import identity
from webapp.integration.models import Delivery, Event, LoopStatus, WebhookEndpoint
from webapp.live.models import LiveSession, LiveState
from webapp.loops import league
from webapp.loops.models import LoopTrend
from webapp.measured.models import Calibration, CalibrationStatus

DELIVER_TASK = "webapp.integration.tasks.deliver_webhook"
#: How far back a scan looks at most.
LOOKBACK = timedelta(days=2)
LIVE_ENDED = (LiveState.DONE, LiveState.TIMED_OUT, LiveState.FAILED, LiveState.CANCELLED)


def _iso(moment) -> str | None:
    return moment.isoformat() if moment else None


def body(event: str, data: dict, *, when=None) -> str:
    """The JSON text of an event's body, as it is signed and sent."""
    stamp = _iso(when or timezone.now())
    return json.dumps({"type": event, "timestamp": stamp, "data": data}, sort_keys=True)


def assessment_data(a: Assessment) -> dict:
    summary = a.summary or {}
    eta = summary.get("eta") or {}
    suggestion = summary.get("suggestion") or {}
    return {
        "assessment": {
            "id": a.pk,
            "name": a.name,
            "site": a.site_id,
            "status": a.status,
            "error": a.error,
            "finished_at": _iso(a.finished_at),
            "eta_mean": eta.get("mean"),
            "eta_worst": eta.get("min"),
            "suggestion": {k: suggestion.get(k) for k in ("kp", "ti", "td", "recommended")}
            if suggestion.get("kp") is not None
            else None,
        },
        "loop": identity.of_assessment(a),
    }


def live_data(s: LiveSession) -> dict:
    return {
        "live_session": {
            "id": s.pk,
            "assessment": s.assessment_id,
            "scenario": s.index,
            "attempt": s.attempt,
            "state": s.state,
            "error": s.error,
            "steps": s.step,
            "finished_at": _iso(s.finished_at),
        },
        "loop": identity.of_assessment(s.assessment),
    }


def calibration_data(c: Calibration) -> dict:
    attached = LoopTrend.objects.select_related("loop").filter(trend_id=c.trend_id).first()
    return {
        "calibration": {
            "id": c.pk,
            "name": c.name,
            "site": c.site_id,
            "trend": c.trend_id,
            "model_version": c.model_version_id,
            "finished_at": _iso(c.finished_at),
        },
        "loop": identity.of_loop(attached.loop) if attached else None,
    }


def loop_status_data(row: league.Row, before: str) -> dict:
    return {
        "loop": identity.of_loop(row.loop),
        "status": {"before": before, "after": row["status"], "reasons": row["reasons"]},
        "eta_mean": row["eta_mean"],
        "eta_worst": row["eta_worst"],
    }


def new_secret() -> str:
    """A signing secret as Standard Webhooks writes one: whsec_ and 24 random bytes in base64."""
    return "whsec_" + base64.b64encode(secrets.token_bytes(24)).decode()


def send(delivery_id: int, *, countdown: float = 0.0) -> None:
    """Queue the delivery's next attempt (the task by name: the web process imports no task)."""
    app.signature(DELIVER_TASK, args=[delivery_id]).apply_async(countdown=countdown)


def _deliver(endpoints: list[WebhookEndpoint], event: str, key: str, data: dict) -> list[int]:
    made = []
    text = None
    for endpoint in endpoints:
        if event not in endpoint.events:
            continue
        text = text or body(event, data)
        try:
            with transaction.atomic():
                d = Delivery.objects.create(
                    endpoint=endpoint,
                    event=event,
                    key=key,
                    body=text,
                    msg_id=f"msg_{secrets.token_hex(12)}",
                )
        except IntegrityError:  # made by a scan before this one
            continue
        made.append(d.pk)
    return made


def _open_keys(by_site: dict, keys: list[str]) -> set[tuple[int, str]]:
    ids = [e.pk for endpoints in by_site.values() for e in endpoints]
    return set(
        Delivery.objects.filter(endpoint_id__in=ids, key__in=keys).values_list("endpoint_id", "key")
    )


def _fresh(by_site, site_id, key, done) -> list[WebhookEndpoint]:
    return [e for e in by_site.get(site_id, []) if (e.pk, key) not in done]


def _scan_assessments(by_site, since) -> list[int]:
    rows = list(
        Assessment.objects.filter(
            site_id__in=by_site, status__in=[Status.DONE, Status.FAILED], finished_at__gte=since
        ).defer("config", "resolved_config", "plan")
    )
    keys = {a.pk: f"assessment:{a.pk}:{a.run_token}" for a in rows}
    done = _open_keys(by_site, list(keys.values()))
    made = []
    for a in rows:
        endpoints = [
            e for e in _fresh(by_site, a.site_id, keys[a.pk], done) if e.created_at <= a.finished_at
        ]
        if endpoints:
            event = Event.ASSESSMENT_DONE if a.status == Status.DONE else Event.ASSESSMENT_FAILED
            made += _deliver(endpoints, event, keys[a.pk], assessment_data(a))
    return made


def _scan_live(by_site, since) -> list[int]:
    rows = list(
        LiveSession.objects.select_related("assessment")
        .filter(assessment__site_id__in=by_site, state__in=LIVE_ENDED, finished_at__gte=since)
        .defer(
            "trajectory", "assessment__config", "assessment__resolved_config", "assessment__plan"
        )
    )
    keys = {s.pk: f"live_session:{s.pk}:{s.attempt}" for s in rows}
    done = _open_keys(by_site, list(keys.values()))
    made = []
    for s in rows:
        site = s.assessment.site_id
        endpoints = [
            e for e in _fresh(by_site, site, keys[s.pk], done) if e.created_at <= s.finished_at
        ]
        if endpoints:
            made += _deliver(endpoints, Event.LIVE_SESSION_ENDED, keys[s.pk], live_data(s))
    return made


def _scan_calibrations(by_site, since) -> list[int]:
    rows = list(
        Calibration.objects.filter(
            site_id__in=by_site, status=CalibrationStatus.DONE, finished_at__gte=since
        )
    )
    keys = {c.pk: f"calibration:{c.pk}" for c in rows}
    done = _open_keys(by_site, list(keys.values()))
    made = []
    for c in rows:
        endpoints = [
            e for e in _fresh(by_site, c.site_id, keys[c.pk], done) if e.created_at <= c.finished_at
        ]
        if endpoints:
            made += _deliver(endpoints, Event.CALIBRATION_DONE, keys[c.pk], calibration_data(c))
    return made


def _scan_loop_status(by_site, now) -> list[int]:
    made = []
    for site_id, endpoints in by_site.items():
        takers = [e for e in endpoints if Event.LOOP_STATUS_CHANGED in e.events]
        if not takers:
            continue
        known = {s.loop_id: s for s in LoopStatus.objects.filter(loop__site_id=site_id)}
        for row in league.league(takers[0].site, now=now):
            before = known.get(row.loop.pk)
            if before is None:  # first seen: nothing to compare with yet
                LoopStatus.objects.create(
                    loop=row.loop, status=row["status"], reasons=row["reasons"]
                )
                continue
            if before.status == row["status"]:
                continue
            key = f"loop:{row.loop.pk}:status:{now.isoformat()}:{row['status']}"
            data = loop_status_data(row, before.status)
            before.status, before.reasons = row["status"], row["reasons"]
            before.save(update_fields=["status", "reasons", "changed_at"])
            made += _deliver(takers, Event.LOOP_STATUS_CHANGED, key, data)
    return made


def scan(*, now=None) -> list[int]:
    """Make the deliveries of every event since the last scan and queue them; their ids."""
    now = now or timezone.now()
    endpoints = list(WebhookEndpoint.objects.filter(active=True).select_related("site"))
    if not endpoints:
        return []
    by_site: dict[int, list[WebhookEndpoint]] = defaultdict(list)
    for e in endpoints:
        by_site[e.site_id].append(e)
    since = max(min(e.created_at for e in endpoints), now - LOOKBACK)
    made = (
        _scan_assessments(by_site, since)
        + _scan_live(by_site, since)
        + _scan_calibrations(by_site, since)
        + _scan_loop_status(by_site, now)
    )
    for pk in made:
        send(pk)
    return made
