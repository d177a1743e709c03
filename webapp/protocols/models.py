"""The records of acceptance: criteria sets and protocols.

A ``CriteriaSet`` holds the ``/acceptance`` of a loop (or of an assessment that belongs to no
loop): name, template and criteria, as the config schema states them. A ``Protocol`` is one
version of a loop's (or an assessment's) acceptance protocol: a draft while it is edited; once
accepted, its content, evidence hashes, HTML and PDF are fixed and it cannot be changed again
(``save`` refuses); an amendment is a new version that points to the one it amends
(``previous``) and shares its ``number``.
"""

from __future__ import annotations

from django.conf import settings
from django.db import models

from webapp.assessments.models import Assessment
from webapp.loops.models import Loop
from webapp.measured.models import Trend
from webapp.sites.models import Site


class CriteriaSet(models.Model):
    """acceptance: {"name", "template", "criteria": [...]} (``/acceptance`` of a config)."""

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="criteria_sets")
    loop = models.OneToOneField(
        Loop, null=True, blank=True, on_delete=models.CASCADE, related_name="criteria_set"
    )
    assessment = models.OneToOneField(
        Assessment, null=True, blank=True, on_delete=models.CASCADE, related_name="criteria_set"
    )
    acceptance = models.JSONField(default=dict)
    updated_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    updated_at = models.DateTimeField(auto_now=True)


class Result(models.TextChoices):
    ACCEPTED = "accepted", "Accepted"
    WITH_REMARKS = "accepted_with_remarks", "Accepted with remarks"
    REJECTED = "rejected", "Rejected"


class SignedError(Exception):
    """A signed protocol was to be changed."""


class Protocol(models.Model):
    """One version of an acceptance protocol.

    acceptance: the criteria it judges by (complete); measured: the step test's loop on the
    trend ({"r", "y", "u", "window", "min_size"}); content: what the document says (built at
    acceptance, ``webapp.protocols.content``); evidence: the SHA-256 of the config, the
    results, the time series and the trend; content_sha256: of content and evidence together.
    """

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="protocols")
    loop = models.ForeignKey(
        Loop, null=True, blank=True, on_delete=models.SET_NULL, related_name="protocols"
    )
    assessment = models.ForeignKey(Assessment, on_delete=models.PROTECT, related_name="protocols")
    trend = models.ForeignKey(
        Trend, null=True, blank=True, on_delete=models.PROTECT, related_name="protocols"
    )
    number = models.PositiveIntegerField(default=0, help_text="The first version's id.")
    version = models.PositiveIntegerField(default=1)
    previous = models.OneToOneField(
        "self", null=True, blank=True, on_delete=models.PROTECT, related_name="amendment"
    )
    acceptance = models.JSONField(default=dict)
    measured = models.JSONField(default=dict, blank=True)
    remarks = models.TextField(blank=True, default="")
    result = models.CharField(max_length=32, choices=Result.choices, blank=True, default="")
    content = models.JSONField(null=True, blank=True)
    evidence = models.JSONField(null=True, blank=True)
    content_sha256 = models.CharField(max_length=64, blank=True, default="")
    html = models.TextField(blank=True, default="")
    pdf = models.BinaryField(null=True, blank=True)
    pdf_sha256 = models.CharField(max_length=64, blank=True, default="", db_index=True)
    accepted_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.PROTECT, related_name="+"
    )
    accepted_at = models.DateTimeField(null=True, blank=True)
    created_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-number", "-version"]
        constraints = [
            models.UniqueConstraint(fields=["number", "version"], name="one_protocol_version")
        ]

    @property
    def signed(self) -> bool:
        return self.accepted_at is not None

    def save(self, *args, **kwargs):
        """Refuses to change a protocol whose stored row is signed (SignedError)."""
        if self.pk is not None:
            stored = Protocol.objects.filter(pk=self.pk).values_list("accepted_at", flat=True)
            if stored.first() is not None:
                raise SignedError("a signed protocol cannot be edited: amend it")
        super().save(*args, **kwargs)
