"""The records of live sessions: one per scenario of an assessment whose controller is
external, and the halves of their scenario results until both are there.

The tables are the ones these models had in the assessments app (``db_table``): moving the
models changed no table (migrations ``assessments.0008_move_live_out`` and ``live.0001``).
"""

from __future__ import annotations

from django.db import models
from django.utils import timezone

from webapp.assessments.models import Assessment


class LiveState(models.TextChoices):
    """The states of a live session (``assessment.loop.live``)."""

    QUEUED = "queued", "Queued"
    WAITING = "waiting", "Waiting for the controller"
    RUNNING = "running", "Running"
    DONE = "done", "Done"
    TIMED_OUT = "timed_out", "Timed out"
    FAILED = "failed", "Failed"
    CANCELLED = "cancelled", "Cancelled"


LIVE_ACTIVE = (LiveState.QUEUED, LiveState.WAITING, LiveState.RUNNING)


class LiveSession(models.Model):
    """The tested run of one scenario with an external controller, driven over the API.

    ``token`` authenticates the controller on this session only. ``attempt`` counts the runs of
    the session (a resume or restart starts a new one; messages of an older attempt are
    ignored). While an attempt runs, its live state is in the channel store (Redis);
    this row holds what outlasts it: the state it ended in, the reason, and the trajectory.
    """

    assessment = models.ForeignKey(
        Assessment, on_delete=models.CASCADE, related_name="live_sessions"
    )
    index = models.PositiveIntegerField(help_text="The scenario index.")
    token = models.CharField(max_length=64, unique=True)
    state = models.CharField(max_length=16, choices=LiveState.choices, default=LiveState.QUEUED)
    attempt = models.PositiveIntegerField(default=1)
    step = models.PositiveIntegerField(default=0, help_text="Exchanges finished.")
    n_steps = models.PositiveIntegerField(default=0, help_text="Exchanges of the whole run.")
    error = models.JSONField(null=True, blank=True)
    info = models.JSONField(null=True, blank=True, help_text="assessment.loop.live.SessionInfo.")
    trajectory = models.BinaryField(
        null=True, blank=True, help_text="zlib JSON rows [step, t, y, r, u, z] finished so far."
    )
    created_at = models.DateTimeField(auto_now_add=True)
    started_at = models.DateTimeField(null=True, blank=True)
    finished_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        db_table = "assessments_livesession"
        ordering = ["assessment_id", "index"]
        constraints = [
            models.UniqueConstraint(fields=["assessment", "index"], name="one_session_per_scenario")
        ]

    def __str__(self) -> str:
        return f"live {self.pk} ({self.assessment_id}#{self.index})"

    @property
    def is_active(self) -> bool:
        return self.state in LIVE_ACTIVE

    @property
    def site_id(self) -> int:
        """The site of the session's assessment (the API's permissions check it)."""
        return self.assessment.site_id


class ScenarioPart(models.Model):
    """Half of a scenario result of a live assessment: the tested run (from the live session)
    or the reference optimisation, stored until the other half is there to combine with."""

    assessment = models.ForeignKey(Assessment, on_delete=models.CASCADE, related_name="parts")
    index = models.PositiveIntegerField()
    kind = models.CharField(max_length=10)  # "tested" | "reference"
    data = models.BinaryField(help_text="zlib JSON of the pipeline's part.")
    created_at = models.DateTimeField(default=timezone.now)

    class Meta:
        db_table = "assessments_scenariopart"
        constraints = [
            models.UniqueConstraint(
                fields=["assessment", "index", "kind"], name="one_part_per_scenario_and_kind"
            )
        ]
