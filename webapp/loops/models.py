"""A site's control loops: the loop as the BMS runs it, the trends attached to it with their
health figures, the assessments run on it, and the recorded changes of its parameters.

A loop points to what it is assessed on (a bundled system type, or an uploaded FMU or model
version, ``system_model``); the records of other apps stay as they are and belong to a loop
through the link rows here (``LoopAssessment``) or through the loop's own records
(``LoopTrend``; calibrations of its trends and versions of its model follow from those).
"""

from __future__ import annotations

from django.conf import settings
from django.db import models

from webapp.assessments.models import Assessment, SystemModel
from webapp.measured.models import Trend
from webapp.sites.models import Site


class Action(models.TextChoices):
    DIRECT = "direct", "Direct (heating: u rises when y falls below r)"
    REVERSE = "reverse", "Reverse (cooling: u rises when y rises above r)"


class Loop(models.Model):
    """One control loop of a site.

    controller: {"type": "pid", "kp" (%/K), "ti" (s or None), "td" (s), "action", "u_min",
    "u_max" (%)}; points: {"y", "u", "r": {"name", "unit"}, "disturbances": [{"name", "unit",
    "variable"}]}, the names the BMS gives them; band: the error band of the health figures
    (units of y); schedule: re-assess every ``every_days`` days (None: never by time), on a new
    trend, after a change of the parameters.
    """

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="loops")
    name = models.CharField(max_length=200)
    equipment = models.CharField(max_length=200, blank=True, default="")
    system_type = models.CharField(
        max_length=100, blank=True, default="", help_text="A bundled system type, by name."
    )
    system_model = models.ForeignKey(
        SystemModel, null=True, blank=True, on_delete=models.SET_NULL, related_name="loops"
    )
    controller = models.JSONField(default=dict)
    points = models.JSONField(default=dict)
    tags = models.JSONField(default=list)
    band = models.FloatField(default=0.5, help_text="Error band of the health figures.")
    every_days = models.PositiveIntegerField(null=True, blank=True)
    on_new_trend = models.BooleanField(default=False)
    on_change = models.BooleanField(default=True)
    # The loop's identity in the building's semantic models (webapp.integration.imports): the
    # Brick entity and the Haystack id that name it (its actuator), and what each import found:
    # {"brick" | "haystack": {"id", "equipment", "actuator", "points": {role: {"id", "name",
    # "unit", "kind", "equip"}}}} (roles y, u, r and "d:" + the FMU input of a disturbance).
    brick_uri = models.CharField(max_length=500, blank=True, default="", db_index=True)
    haystack_id = models.CharField(max_length=200, blank=True, default="", db_index=True)
    semantic = models.JSONField(default=dict, blank=True)
    # Claimed by the check that decides whether the loop is due (webapp.loops.schedule), so
    # two checks at once never start two runs.
    claimed_until = models.DateTimeField(null=True, blank=True)
    created_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["name"]
        constraints = [models.UniqueConstraint(fields=["site", "name"], name="one_loop_name")]

    def __str__(self) -> str:
        return self.name

    @property
    def system_label(self) -> str:
        if self.system_model_id:
            m = self.system_model
            return f"{m.name} (model version {m.version})" if m.parent_id else m.name
        return self.system_type


class LoopTrend(models.Model):
    """A trend log attached to a loop, its bytes kept by sha256 (``assessments.blobs``), read
    by the loop's point names; ``health`` holds the figures of ``assessment.measured.health``,
    taken by a worker: neither ``health`` nor ``error`` while it is pending."""

    loop = models.ForeignKey(Loop, on_delete=models.CASCADE, related_name="trends")
    trend = models.ForeignKey(
        Trend, null=True, blank=True, on_delete=models.SET_NULL, related_name="loop_trends"
    )
    name = models.CharField(max_length=200)
    original_filename = models.CharField(max_length=255, blank=True, default="")
    sha256 = models.CharField(max_length=64)
    size_bytes = models.BigIntegerField(default=0)
    start = models.DateTimeField(null=True, blank=True)
    stop = models.DateTimeField(null=True, blank=True)
    health = models.JSONField(null=True, blank=True)
    error = models.JSONField(null=True, blank=True)
    uploaded_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-created_at"]

    @property
    def state(self) -> str:
        """pending (a worker takes its figures), done, or failed (``error`` says why)."""
        if self.error:
            return "failed"
        return "done" if self.health else "pending"


class Trigger(models.TextChoices):
    MANUAL = "manual", "Started by hand"
    SCHEDULE = "schedule", "Every N days"
    TREND = "trend", "A new trend"
    CHANGE = "change", "A change of the parameters"


class LoopAssessment(models.Model):
    """An assessment that belongs to a loop, why it ran, and what changed since the loop's
    assessment before it (``changes``: filled in once it is done)."""

    loop = models.ForeignKey(Loop, on_delete=models.CASCADE, related_name="runs")
    assessment = models.OneToOneField(Assessment, on_delete=models.CASCADE, related_name="loop_run")
    trigger = models.CharField(max_length=16, choices=Trigger.choices, default=Trigger.MANUAL)
    changes = models.JSONField(null=True, blank=True)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-created_at"]


class ParameterChange(models.Model):
    """ "Applied": the loop's controller parameters were changed in the BMS (which set, when,
    by whom); ``before`` and ``after`` are the loop's controller dicts."""

    loop = models.ForeignKey(Loop, on_delete=models.CASCADE, related_name="changes")
    before = models.JSONField()
    after = models.JSONField()
    source = models.CharField(
        max_length=200, blank=True, default="", help_text="Which set, e.g. a suggestion."
    )
    assessment = models.ForeignKey(
        Assessment, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    note = models.TextField(blank=True, default="")
    applied_at = models.DateTimeField()
    recorded_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-applied_at"]
