"""Measured data of a site: uploaded trend logs (mapped to an FMU's variables) and the
calibrations run on them.

A trend's bytes are kept in the database (``webapp.assessments.blobs``, by sha256), like every
upload. A calibration that finished can be stored as a model version: a new SystemModel of the
same site with the same FMU, the calibrated parameter values, its version number and parent
(``SystemModel.parameters``, ``version``, ``parent``); ``Calibration.model_version`` says which
calibration made it.
"""

from __future__ import annotations

from django.conf import settings
from django.db import models

from webapp.assessments.models import SystemModel, Upload
from webapp.sites.models import Site


class Trend(Upload):
    """An uploaded trend CSV of a site, read with ``options`` against ``system_model``.

    options: how it is read ({"timezone", "time_column", "step", "max_gap",
    "change_of_value"}); detected: what reading found ({"time_column", "time_format",
    "separator", "decimal", "layout", "points": [{"name", "unit"}], "rows", "start", "stop",
    "gaps", "notes"}); mapping: point -> {"variable", "unit"} (the unit in the file).
    """

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="trends")
    system_model = models.ForeignKey(SystemModel, on_delete=models.CASCADE, related_name="trends")
    options = models.JSONField(default=dict)
    detected = models.JSONField(default=dict)
    mapping = models.JSONField(default=dict)

    def points(self) -> list[str]:
        return [p["name"] for p in self.detected.get("points", [])]


class CalibrationStatus(models.TextChoices):
    QUEUED = "queued", "Queued"
    RUNNING = "running", "Running"
    DONE = "done", "Done"
    FAILED = "failed", "Failed"
    CANCELLED = "cancelled", "Cancelled"


class Calibration(models.Model):
    """One calibration of a trend's system model: the request as written (goals, tuners,
    classes, validation; no server paths), its progress, its result and the fit figure."""

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="calibrations")
    trend = models.ForeignKey(Trend, on_delete=models.CASCADE, related_name="calibrations")
    name = models.CharField(max_length=200)
    request = models.JSONField(help_text="goals, tuners, classes, validation, method, ...")
    status = models.CharField(
        max_length=16, choices=CalibrationStatus.choices, default=CalibrationStatus.QUEUED
    )
    progress = models.JSONField(default=dict)
    result = models.JSONField(null=True, blank=True)
    figure = models.TextField(blank=True, default="", help_text="plotly JSON of the fit")
    error = models.JSONField(null=True, blank=True)
    model_version = models.OneToOneField(
        SystemModel,
        null=True,
        blank=True,
        on_delete=models.SET_NULL,
        related_name="made_by_calibration",
    )
    created_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)
    started_at = models.DateTimeField(null=True, blank=True)
    finished_at = models.DateTimeField(null=True, blank=True)
    # The task's lease (webapp.measured.leases): who runs it, its last beat, times sent again.
    holder = models.CharField(max_length=32, blank=True, default="")
    beat_at = models.DateTimeField(null=True, blank=True)
    resent = models.PositiveIntegerField(default=0)

    class Meta:
        ordering = ["-created_at"]

    def __str__(self) -> str:
        return self.name
