"""The records of the BMS integration: a site's webhook endpoints, each event delivered to one
with every attempt, and the last status of each loop that the events compare with.

An endpoint's ``secret`` signs its deliveries (Standard Webhooks: ``whsec_`` and base64); the
API shows it once, when the endpoint is made. A delivery is one event for one endpoint, made
once (``key``: the event's own, e.g. an assessment's run); ``attempts`` holds each try with
its time, so the retries' spacing is on record.
"""

from __future__ import annotations

import json

from django.conf import settings
from django.db import models

from webapp.loops.models import Loop
from webapp.sites.models import Site


class Event(models.TextChoices):
    ASSESSMENT_DONE = "assessment.done", "An assessment is done"
    ASSESSMENT_FAILED = "assessment.failed", "An assessment failed"
    LIVE_SESSION_ENDED = "live_session.ended", "A live session ended"
    CALIBRATION_DONE = "calibration.done", "A calibration is done"
    LOOP_STATUS_CHANGED = "loop.status_changed", "A loop's status changed"


class WebhookEndpoint(models.Model):
    """Where a site's events go: an http(s) URL (checked against SSRF: ``outbound``), the
    events it takes, its signing secret. After ``settings.WEBHOOK_DISABLE_AFTER`` deliveries in
    a row that failed for good, it is disabled with the reason."""

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="webhook_endpoints")
    url = models.URLField(max_length=2000)
    events = models.JSONField(default=list)
    description = models.CharField(max_length=200, blank=True, default="")
    secret = models.CharField(max_length=100)
    active = models.BooleanField(default=True)
    disabled_reason = models.CharField(max_length=500, blank=True, default="")
    failures_in_a_row = models.PositiveIntegerField(default=0)
    created_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["site_id", "pk"]

    def __str__(self) -> str:
        return self.url


class DeliveryStatus(models.TextChoices):
    PENDING = "pending", "Being delivered"
    DELIVERED = "delivered", "Delivered"
    FAILED = "failed", "Failed for good"


class Delivery(models.Model):
    """One event for one endpoint: its body as signed, and every attempt ({"at", "status",
    "error", "duration_s"}); ``msg_id`` is the ``webhook-id`` a receiver deduplicates by."""

    endpoint = models.ForeignKey(
        WebhookEndpoint, on_delete=models.CASCADE, related_name="deliveries"
    )
    event = models.CharField(max_length=40, choices=Event.choices)
    key = models.CharField(max_length=200)
    msg_id = models.CharField(max_length=64, unique=True)
    body = models.TextField()
    status = models.CharField(
        max_length=16, choices=DeliveryStatus.choices, default=DeliveryStatus.PENDING
    )
    attempts = models.JSONField(default=list)
    last_status_code = models.PositiveIntegerField(null=True, blank=True)
    last_error = models.TextField(blank=True, default="")
    created_at = models.DateTimeField(auto_now_add=True)
    finished_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at", "-pk"]
        constraints = [
            models.UniqueConstraint(fields=["endpoint", "key"], name="one_delivery_per_event")
        ]

    @property
    def site_id(self) -> int:
        return self.endpoint.site_id

    @property
    def body_json(self):
        return json.loads(self.body)


class LoopStatus(models.Model):
    """The league status of a loop when the events last looked (``loop.status_changed``)."""

    loop = models.OneToOneField(Loop, on_delete=models.CASCADE, related_name="last_status")
    status = models.CharField(max_length=32)
    reasons = models.JSONField(default=list)
    changed_at = models.DateTimeField(auto_now=True)
