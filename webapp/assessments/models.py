"""Database records: uploaded system models, assessments and one row per scenario result.

Time series are not kept in the assessment: each ScenarioResult holds its trajectories
compressed (``timeseries``) and a downsampled copy for the pages (``preview``).
"""

from __future__ import annotations

from datetime import timedelta

from django.conf import settings
from django.db import models
from django.utils import timezone

from assessment.advice import outcome
from webapp.assessments import summary_progress
from webapp.sites.models import Site


def _fmu_upload_path(instance: SystemModel, filename: str) -> str:
    # Named by content hash: the user's file name never becomes a path on the server.
    return f"fmus/site-{instance.site_id}/{instance.sha256}.fmu"


class Upload(models.Model):
    """What every uploaded file of a site records; the file is named by its content hash."""

    name = models.CharField(max_length=200)
    description = models.TextField(blank=True, default="")
    original_filename = models.CharField(max_length=255)
    sha256 = models.CharField(max_length=64)
    size_bytes = models.BigIntegerField()
    uploaded_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        abstract = True
        ordering = ["-created_at"]

    def __str__(self) -> str:
        return self.name


class SystemModel(Upload):
    """An uploaded FMU of a site, checked before it was stored, with its variables."""

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="system_models")
    file = models.FileField(upload_to=_fmu_upload_path, max_length=300)
    fmi_version = models.CharField(max_length=16, blank=True, default="")
    model_name = models.CharField(max_length=200, blank=True, default="")
    model_info = models.JSONField(default=dict)
    warnings = models.JSONField(default=list)
    # A model version: the parent's FMU with calibrated parameter values (webapp.measured).
    parent = models.ForeignKey(
        "self", null=True, blank=True, on_delete=models.SET_NULL, related_name="versions"
    )
    version = models.PositiveIntegerField(default=1)
    parameters = models.JSONField(default=dict, help_text="Start values the engine applies.")
    # The bundled system type whose FMU this is ("" for an FMU of the user's): its operating
    # boundaries and loop are the defaults of an assessment on it and on its versions.
    system_type = models.CharField(max_length=100, blank=True, default="")

    def version_info(self) -> dict | None:
        """Which model version this is (None for an upload that is no version)."""
        if self.parent_id is None:
            return None
        return {
            "id": self.pk,
            "name": self.name,
            "version": self.version,
            "parent": self.parent_id,
            "parameters": self.parameters,
        }

    def variables(self, causality: str) -> list[dict]:
        """The model description's variables of one causality (input, output, parameter)."""
        key = {"input": "inputs", "output": "outputs", "parameter": "parameters"}[causality]
        return list(self.model_info.get(key, []))


def _series_upload_path(instance: SeriesFile, filename: str) -> str:
    # Named by content hash, like an FMU: the user's file name never becomes a path.
    return f"series/site-{instance.site_id}/{instance.sha256}.csv"


class SeriesFile(Upload):
    """An uploaded measured series (a csv file with a header row) of a site, checked before it
    was stored. A config names it by id (``"series": <id>`` of a csv input function)."""

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="series_files")
    file = models.FileField(upload_to=_series_upload_path, max_length=300)
    columns = models.JSONField(default=list, help_text="The names of the header row.")
    n_rows = models.PositiveIntegerField(default=0, help_text="Data rows.")


class Status(models.TextChoices):
    DRAFT = "draft", "Draft"
    QUEUED = "queued", "Queued"
    RUNNING = "running", "Running"
    SUMMARIZING = "summarizing", "Summarizing"
    DONE = "done", "Done"
    FAILED = "failed", "Failed"
    CANCELLED = "cancelled", "Cancelled"


ACTIVE_STATUSES = (Status.QUEUED, Status.RUNNING, Status.SUMMARIZING)


class Assessment(models.Model):
    """One assessment: the config as the user wrote it, its run state and its summary."""

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="assessments")
    name = models.CharField(max_length=200)
    system_model = models.ForeignKey(
        SystemModel, null=True, blank=True, on_delete=models.PROTECT, related_name="assessments"
    )
    config = models.JSONField(help_text="The config as written, without server paths.")
    status = models.CharField(max_length=16, choices=Status.choices, default=Status.DRAFT)
    error = models.JSONField(null=True, blank=True)
    run_token = models.CharField(max_length=32, blank=True, default="")
    resolved_config = models.JSONField(null=True, blank=True, help_text="Full config from plan().")
    plan = models.JSONField(null=True, blank=True, help_text="Scenarios from plan().")
    parameter_names = models.JSONField(default=list)
    n_scenarios = models.PositiveIntegerField(default=0)
    seed = models.BigIntegerField(null=True, blank=True)
    version = models.CharField(max_length=40, blank=True, default="")
    fmu_sha256 = models.CharField(max_length=64, blank=True, default="")
    summary = models.JSONField(null=True, blank=True)
    created_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    cloned_from = models.ForeignKey(
        "self", null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)
    queued_at = models.DateTimeField(null=True, blank=True)
    started_at = models.DateTimeField(null=True, blank=True)
    finished_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at"]
        indexes = [models.Index(fields=["site", "-created_at"])]

    def __str__(self) -> str:
        return self.name

    @property
    def is_active(self) -> bool:
        return self.status in ACTIVE_STATUSES

    @property
    def system_label(self) -> str:
        """What is assessed, for lists: the uploaded model or the bundled system type/model."""
        if self.system_model_id:
            m = self.system_model
            return f"{m.name} (model version {m.version})" if m.parent_id else m.name
        system = self.config.get("system")
        if isinstance(system, str):
            return system
        if isinstance(system, dict):
            return system.get("type") or system.get("model") or "FMU"
        return ""

    def progress(self, n_done: int | None = None) -> dict:
        """Scenarios done of total, percent, elapsed and estimated time left (s)."""
        if n_done is None:
            n_done = self.results.count() if self.n_scenarios else 0
        total = self.n_scenarios
        now = timezone.now()
        elapsed = None
        left = None
        if self.started_at:
            end = self.finished_at or now
            elapsed = max(0.0, (end - self.started_at).total_seconds())
            if self.is_active and 0 < n_done < total:
                left = elapsed / n_done * (total - n_done)
            elif self.is_active and total and n_done >= total:
                left = 0.0
        # A run whose tasks showed no progress for a while has no time left to show.
        stalled = self.progress_stalled(now)
        summary = self._summary_progress()
        if summary is not None:
            # The summary's own stage and its runs: "suggestion: holdout 23 of 50".
            left = summary.get("stage_left_s")
        if stalled:
            left = None
        if self.status == Status.DONE:
            percent = 100.0
        elif total:
            # The summary (verification) is the last step: hold the bar below 100 % until it is.
            percent = min(99.0, 100.0 * n_done / total)
        else:
            percent = 0.0
        return {
            "id": self.pk,
            "status": self.status,
            "n_done": n_done,
            "n_total": total,
            "percent": round(percent, 1),
            "elapsed_s": None if elapsed is None else round(elapsed, 1),
            "time_left_s": None if left is None else round(left, 1),
            "stalled": stalled,
            "error": self.error,
            "summary": summary,
        }

    def progress_stalled(self, now=None) -> bool:
        """True when a running run showed no progress for LEASE_S seconds (its page then shows
        no time left): no lease of its run beat since then (the watchdog takes such leases for
        lost)."""
        if self.status != Status.RUNNING:
            return False
        last = (
            TaskLease.objects.filter(assessment=self, run_token=self.run_token)
            .order_by("-beat_at")
            .values_list("beat_at", flat=True)
            .first()
        )
        silent_since = (now or timezone.now()) - timedelta(seconds=settings.LEASE_S)
        return last is not None and last < silent_since

    def _summary_progress(self) -> dict | None:
        """Where the summary stands while it runs (webapp.assessments.summary_progress)."""
        if self.status != Status.SUMMARIZING or not self.run_token:
            return None
        return summary_progress.read(self.pk, self.run_token)


class ScenarioResult(models.Model):
    """The result of one scenario, stored as soon as it is computed (once per index)."""

    assessment = models.ForeignKey(Assessment, on_delete=models.CASCADE, related_name="results")
    index = models.PositiveIntegerField()
    parameters = models.JSONField(default=dict)
    status = models.CharField(max_length=8)  # "ok" | "failed"
    error = models.JSONField(null=True, blank=True)
    warnings = models.JSONField(default=list)
    eta = models.FloatField(null=True, blank=True)
    feasible = models.BooleanField(
        null=True, blank=True, help_text="False: no controller can reach the setpoints."
    )
    infeasible_reason = models.TextField(
        blank=True, default="", help_text="Why no controller can reach the setpoints."
    )
    start = models.JSONField(
        null=True, blank=True, help_text="The steady point the window starts from: u, y, r."
    )
    kpi_tested = models.JSONField(default=dict)
    kpi_reference = models.JSONField(default=dict)
    reference = models.JSONField(default=dict, help_text="Optimal kp, ti, td, fun, nfev, ...")
    timeseries = models.BinaryField(
        null=True, blank=True, help_text="npz (deflate) of the trajectories."
    )
    preview = models.BinaryField(null=True, blank=True, help_text="zlib JSON, downsampled.")
    duration_s = models.FloatField(null=True, blank=True)
    created_at = models.DateTimeField(default=timezone.now)

    class Meta:
        ordering = ["index"]
        constraints = [
            models.UniqueConstraint(fields=["assessment", "index"], name="one_result_per_scenario")
        ]

    def __str__(self) -> str:
        return f"{self.assessment_id}#{self.index}"

    @property
    def outcome(self) -> outcome.Outcome:
        """Status, reason and notes as every page, CSV and API answer shows them."""
        return outcome.decide(
            status=self.status,
            feasible=self.feasible,
            reason=self.infeasible_reason,
            error=self.error,
            warnings=self.warnings or (),
            # the flag as a field of its own or in the start point ({"u", "y", "saturated"})
            start_saturated=bool(
                getattr(self, "start_saturated", False) or (self.start or {}).get("saturated")
            ),
        )


class TaskLease(models.Model):
    """A batch task of a run while it is out: which scenario it runs and when it last showed
    progress. The watchdog (webapp.assessments.watchdog) sends a batch again whose lease went
    silent; a scenario whose task was lost twice while running it is failed, not run again."""

    assessment = models.ForeignKey(Assessment, on_delete=models.CASCADE, related_name="leases")
    run_token = models.CharField(max_length=32)
    batch = models.PositiveIntegerField()
    indices = models.JSONField(default=list, help_text="The scenario indices of the batch.")
    current = models.IntegerField(null=True, blank=True, help_text="The scenario in flight.")
    losses = models.PositiveIntegerField(
        default=0, help_text="Deliveries that found `current` in flight: its worker was lost."
    )
    resent = models.PositiveIntegerField(default=0, help_text="Times the watchdog sent it again.")
    holder = models.CharField(
        max_length=32, blank=True, default="", help_text="The delivery that runs it, if any."
    )
    beat_at = models.DateTimeField(default=timezone.now)
    done = models.BooleanField(default=False)

    class Meta:
        constraints = [
            models.UniqueConstraint(
                fields=["assessment", "run_token", "batch"], name="one_lease_per_batch"
            )
        ]


class StoredFile(models.Model):
    """An uploaded file's bytes in the database, content-addressed: what a worker on any host
    needs (webapp.assessments.blobs caches it per host by its sha256)."""

    sha256 = models.CharField(max_length=64, primary_key=True)
    size_bytes = models.BigIntegerField()
    data = models.BinaryField()
    created_at = models.DateTimeField(auto_now_add=True)
