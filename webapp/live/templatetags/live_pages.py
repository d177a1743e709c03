"""Template tags of the live sessions shown on other pages."""

from django import template

from webapp.live import flow

register = template.Library()


@register.simple_tag
def live_sessions(assessment) -> list[dict]:
    """The live sessions of an external-controller assessment with their state now (none for
    any other assessment)."""
    return [flow.status_of(s) for s in assessment.live_sessions.all()]
