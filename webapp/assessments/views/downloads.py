"""Downloads of an assessment: its scenarios as CSV, its results as JSON, one scenario's time
series, and the engine's self-contained HTML report."""

from __future__ import annotations

import json

from django.contrib.auth.decorators import login_required
from django.http import Http404, HttpResponse
from django.shortcuts import get_object_or_404
from django.views.decorators.http import require_GET

from assessment.report.html import report_html
from webapp.assessments import results
from webapp.assessments.models import ScenarioResult, Status
from webapp.assessments.views.lookups import visible_assessment


def _download(body: str, filename: str, content_type: str) -> HttpResponse:
    response = HttpResponse(body, content_type=f"{content_type}; charset=utf-8")
    response["Content-Disposition"] = f'attachment; filename="{filename}"'
    return response


@login_required
@require_GET
def scenario_timeseries_csv(request, pk: int, index: int):
    a = visible_assessment(request, pk)
    row = get_object_or_404(ScenarioResult, assessment=a, index=index)
    header, table = results.timeseries_table(row)
    return _download(
        results.to_csv(header, table), f"assessment-{a.pk}-scenario-{index}.csv", "text/csv"
    )


@login_required
@require_GET
def results_csv(request, pk: int):
    a = visible_assessment(request, pk)
    header, table = results.kpi_table(a)
    return _download(results.to_csv(header, table), f"assessment-{a.pk}-scenarios.csv", "text/csv")


@login_required
@require_GET
def results_json(request, pk: int):
    a = visible_assessment(request, pk)
    mode = "full" if request.GET.get("timeseries") in ("1", "full") else "none"
    body = json.dumps(results.results_dict(a, trajectories=mode), indent=1, allow_nan=False)
    return _download(body, f"assessment-{a.pk}-results.json", "application/json")


@login_required
@require_GET
def report_download(request, pk: int):
    """The engine's self-contained HTML report (plotly inlined, opens offline)."""
    a = visible_assessment(request, pk)
    if a.status != Status.DONE:
        raise Http404("the report exists once the assessment is done")
    html = report_html(results.results_dict(a, trajectories="preview"))
    return _download(html, f"assessment-{a.pk}-report.html", "text/html")
