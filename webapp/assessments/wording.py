"""The report's sentences for a facility manager, from ``assessment.report.narrative`` (which the
engine's report.html uses too): one wording for both."""

from __future__ import annotations

from assessment.report.labels import num, percent
from assessment.report.narrative import report_text as _report_text
from webapp.assessments import results

__all__ = ["num", "percent", "report_text"]


def report_text(assessment) -> dict:
    """The report's paragraphs of an assessment (see ``assessment.report.narrative.report_text``)."""
    return _report_text(results.results_dict(assessment), system_label=assessment.system_label)
