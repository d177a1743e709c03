"""How many scenario results each assessment has stored (its progress), in one query."""

from __future__ import annotations

from django.db.models import Count

from webapp.assessments.models import ScenarioResult


def result_counts(assessments) -> dict[int, int]:
    """{assessment id: stored scenario results} for ``assessments`` (absent: none stored)."""
    ids = [a.pk for a in assessments]
    return dict(
        ScenarioResult.objects.filter(assessment_id__in=ids)
        .values("assessment_id")
        .annotate(n=Count("id"))
        .values_list("assessment_id", "n")
    )
