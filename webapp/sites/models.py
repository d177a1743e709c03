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


class TemperatureUnit(models.TextChoices):
    """The unit a trend's temperature is read in when its column names none (the units'
    names of ``assessment.measured.units``)."""

    NONE = "", "none: a point without a unit is in its FMU variable's unit"
    DEGC = "degC", "°C"
    KELVIN = "K", "K"
    DEGF = "degF", "°F"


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
    # A trend's temperature whose column has no unit is read in this unit (the upload
    # proposes it, the trend keeps the one it was uploaded with; webapp.measured.trendfile).
    temperature_unit = models.CharField(
        max_length=8, blank=True, default="", choices=TemperatureUnit.choices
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


class Invitation(models.Model):
    """An engineer's invitation of a user name to a site, as a role: the person accepts it
    (their Sites page, or the link with ``token``, where a new user chooses a password), so
    nobody is added to a site without consent. Valid for ``VALID_DAYS``."""

    VALID_DAYS = 7

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="invitations")
    username = models.CharField(max_length=150)
    role = models.CharField(max_length=16, choices=Role.choices, default=Role.VIEWER)
    token = models.CharField(max_length=64, unique=True)
    invited_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, on_delete=models.SET_NULL, related_name="+"
    )
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        constraints = [
            models.UniqueConstraint(fields=["site", "username"], name="one_invitation_per_name")
        ]

    def __str__(self) -> str:
        return f"{self.username} invited to {self.site} ({self.role})"


class FirstPassword(models.Model):
    """A user whose password someone else set (the first user's generated one): they choose
    their own at their next page before anything else (``webapp.sites.middleware``)."""

    user = models.OneToOneField(
        settings.AUTH_USER_MODEL, on_delete=models.CASCADE, related_name="first_password"
    )
    created_at = models.DateTimeField(auto_now_add=True)
