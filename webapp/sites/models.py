"""A site is a building; users belong to sites as engineers (run) or viewers (read)."""

from __future__ import annotations

from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from django.conf import settings
from django.core.exceptions import ValidationError
from django.db import models


class Role(models.TextChoices):
    ENGINEER = "engineer", "Engineer"
    VIEWER = "viewer", "Viewer"


def validate_timezone(value: str) -> None:
    """An IANA time zone name that this machine's zone database knows."""
    try:
        ZoneInfo(value)
    except (ZoneInfoNotFoundError, ValueError):
        message = f"'{value}' is not a time zone (an IANA name, e.g. Europe/Berlin)"
        raise ValidationError(message) from None


def _default_timezone() -> str:
    """The time zone of the installation (LOOPCHECK_TIME_ZONE), for a site that names none."""
    return settings.TIME_ZONE


class Site(models.Model):
    """A building whose system models and assessments only its members see."""

    name = models.CharField(max_length=200, unique=True)
    description = models.TextField(blank=True, default="")
    # IANA name of the building's local time: pages show times in it (they are stored in UTC)
    # and a trend's local time stamps are read in it unless the upload says otherwise.
    timezone = models.CharField(
        max_length=64, default=_default_timezone, validators=[validate_timezone]
    )
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["name"]

    def __str__(self) -> str:
        return self.name


class Membership(models.Model):
    """A user's role at one site."""

    user = models.ForeignKey(
        settings.AUTH_USER_MODEL, on_delete=models.CASCADE, related_name="memberships"
    )
    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="memberships")
    role = models.CharField(max_length=16, choices=Role.choices, default=Role.VIEWER)

    class Meta:
        constraints = [
            models.UniqueConstraint(fields=["user", "site"], name="one_membership_per_site")
        ]

    def __str__(self) -> str:
        return f"{self.user} at {self.site} ({self.role})"
