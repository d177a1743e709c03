"""The reading pages: dashboard and its progress, an assessment's results, a scenario's step
response, the printable report, and two assessments compared."""

from __future__ import annotations

import json

from django.contrib.auth.decorators import login_required
from django.http import HttpResponse, JsonResponse
from django.shortcuts import get_object_or_404, render
from django.views.decorators.http import require_GET

from assessment.report import labels, narrative, run_figures
from webapp.assessments import comparison, figures, rerun, results, systems, table
from webapp.assessments.counts import result_counts
from webapp.assessments.models import (
    ACTIVE_STATUSES,
    Assessment,
    ScenarioResult,
    SeriesFile,
    Status,
    SystemModel,
)
from webapp.assessments.views.lookups import visible_assessment
from webapp.assessments.wording import report_text
from webapp.sites import access
from webapp.sites.models import Role

#: The fields of a scenario result that its step-response figure reads (not the time series).
FIGURE_FIELDS = (
    "preview",
    "index",
    "eta",
    "reference",
    "kpi_tested",
    "kpi_reference",
    "parameters",
    "status",
    "error",
    "warnings",
)

# --------------------------------------------------------------------------- dashboard


@login_required
@require_GET
def dashboard(request):
    assessments = list(
        access.visible(Assessment.objects.select_related("site", "system_model"), request.user)[
            :200
        ]
    )
    counts = result_counts(assessments)
    rows = [(a, a.progress(counts.get(a.pk, 0))) for a in assessments]
    sites = access.sites_of(request.user)
    engineer_sites = list(access.sites_of(request.user, role=Role.ENGINEER))
    models_ = access.visible(SystemModel.objects.select_related("site"), request.user)[:100]
    series_files = access.visible(SeriesFile.objects.select_related("site"), request.user)[:100]
    return render(
        request,
        "assessments/dashboard.html",
        {
            "rows": rows,
            "sites": sites,
            "engineer_sites": engineer_sites,
            "system_models": models_,
            "series_files": series_files,
            "system_types": systems.system_types(),
        },
    )


@login_required
@require_GET
def progress(request):
    """Progress of the visible assessments named in ?ids=1,2,3 (all active ones when absent)."""
    qs = access.visible(Assessment.objects.all(), request.user)
    ids = [int(x) for x in request.GET.get("ids", "").split(",") if x.strip().isdigit()]
    qs = qs.filter(pk__in=ids) if ids else qs.filter(status__in=ACTIVE_STATUSES)
    items = list(qs[:500])
    counts = result_counts(items)
    return JsonResponse({"assessments": [a.progress(counts.get(a.pk, 0)) for a in items]})


# --------------------------------------------------------------------------- results


def _run(a: Assessment, scenarios: list[dict]) -> dict:
    """The results.json parts of an assessment that its figures and sentences read."""
    return {
        "config": a.resolved_config or a.config,
        "scenarios": scenarios,
        "summary": a.summary or {},
        "parameter_names": a.parameter_names,
    }


def _step_figure(a: Assessment, row: ScenarioResult, units: dict | None = None) -> str:
    """The step-response figure (JSON) of one stored scenario, from its preview, as
    report.html draws it."""
    scenario = results.scenario_dict(row, trajectories="preview", summary=a.summary)
    return figures.step_response(
        scenario,
        _run(a, []),
        variable_units=systems.units_of(a) if units is None else units,
    )


def _figures(a: Assessment, scenarios: list[dict], *, eta_params: bool = True) -> dict:
    """A page's figures of the run: eta over the parameters (unless ``eta_params`` is false)
    and over the scenarios, and the step response it opens with (``run_figures.step_scenario``)."""
    if not scenarios:
        return {}
    run, units = _run(a, scenarios), systems.units_of(a)
    figs = figures.eta_figures(run, variable_units=units)
    if not eta_params:
        figs.pop("eta_params")
    first = run_figures.step_scenario(run)
    if first is not None:
        row = ScenarioResult.objects.only(*FIGURE_FIELDS).get(assessment=a, index=first["index"])
        figs["step"] = _step_figure(a, row, units)
        figs["step_index"] = first["index"]
    return figs


def _results_table(a: Assessment, rows, kpi_names, index_kpi: str, units: dict):
    """The columns of the scenario table and its rows as HTML (worst cases and verified
    scenarios marked); ``units``: ``labels.run_units`` of the run."""
    summary = a.summary or {}
    worst = set(summary.get("worst_cases") or [])
    verification = {
        v["index"]: v for v in ((summary.get("verification") or {}).get("scenarios") or [])
    }
    columns = table.columns(
        a.parameter_names,
        kpi_names,
        index_kpi,
        verified=bool(verification),
        y_unit=units["y"],
        units=units["variables"],
        kp_unit=units["kp"],
    )
    return columns, table.rows_html(rows, columns, worst, verification)


@login_required
@require_GET
def assessment_detail(request, pk: int):
    a = visible_assessment(request, pk)
    rows = list(results.light_rows(a))
    kpi_names = results.kpi_names(rows)
    scenarios = [results.scenario_dict(r) for r in rows]
    summary = a.summary or {}
    index_kpi = summary.get("kpi") or ((a.resolved_config or {}).get("kpi") or {}).get(
        "index", "itae"
    )
    document = _run(a, scenarios)
    units = labels.run_units(document, systems.units_of(a))
    columns, table_html = _results_table(a, rows, kpi_names, index_kpi, units)
    return render(
        request,
        "assessments/detail.html",
        {
            "bound_caveat": narrative.bound_caveat(
                summary.get("suggestion"), document["config"], kp_unit=units["kp"]
            ),
            "reference_caveat": narrative.reference_bound_caveat(document),
            # the checks' operating points named as the table names the parameters
            "holdout_points": [
                (narrative.point_words(f["parameters"], units), f["reason"])
                for f in (summary.get("holdout") or {}).get("failures") or []
            ],
            "falsification": narrative.falsification_words(summary, units),
            "next_steps": narrative.next_steps(document),
            "can_rerun": rerun.suggested_controller(a) is not None,
            "a": a,
            "progress": a.progress(len(rows)),
            "table_html": table_html,
            "columns": columns,
            "n_more": sum(1 for c in columns if c.more),
            "n_rows": len(rows),
            "ok_rows": [r for r in rows if r.status == "ok"],
            "kpi_names": kpi_names,
            "index_kpi": index_kpi,
            "summary": summary,
            "figs": _figures(a, scenarios),
            "can_edit": access.can_edit(request.user, a.site_id),
            "config_text": json.dumps(a.config, indent=2),
            "failed": [r for r in rows if r.status != "ok"],
            "others": access.visible(
                Assessment.objects.exclude(pk=a.pk).filter(status=Status.DONE), request.user
            )[:50],
        },
    )


@login_required
@require_GET
def scenario_figure(request, pk: int, index: int):
    a = visible_assessment(request, pk)
    row = get_object_or_404(ScenarioResult.objects.defer("timeseries"), assessment=a, index=index)
    return HttpResponse(_step_figure(a, row), content_type="application/json")


# --------------------------------------------------------------------------- report, compare


@login_required
@require_GET
def report(request, pk: int):
    """The plain-language, printable report for the facility manager."""
    a = visible_assessment(request, pk)
    rows = list(results.light_rows(a))
    scenarios = [results.scenario_dict(r) for r in rows]
    summary = a.summary or {}
    figs = _figures(a, scenarios, eta_params=False) if summary else {}
    return render(
        request,
        "assessments/report.html",
        {"a": a, "summary": summary, "text": report_text(a), "figs": figs},
    )


@login_required
@require_GET
def compare(request):
    """Two assessments side by side; B may still run (the page follows it until it is done)."""
    visible = access.visible(
        Assessment.objects.select_related("site", "system_model"), request.user
    )
    choices = list(visible.filter(status=Status.DONE)[:200])
    a_id, b_id = request.GET.get("a"), request.GET.get("b")
    default_a, default_b = comparison.default_pair(choices)
    context = {"choices": choices, "a": None, "b": None, "pick_a": default_a, "pick_b": default_b}
    if a_id and b_id and a_id.isdigit() and b_id.isdigit():
        a = get_object_or_404(visible, pk=int(a_id))
        b = get_object_or_404(visible, pk=int(b_id))
        for extra in (a, b):
            if extra not in choices:
                choices.append(extra)
        found = comparison.compare(a, b)
        pairs = [(r.index, r.eta_a, r.eta_b) for r in found["rows"]]
        context.update(
            a=a,
            b=b,
            pick_a=a.pk,
            pick_b=b.pk,
            cmp=found,
            table=found["rows"],
            kpi=found["kpi"],
            same_plan=found["same_plan"],
            # A run not done yet has no counts to compare: it is shown with its progress
            # instead of a comparison that would say "0 counted" and "not the same scenarios".
            waiting=[
                (x, label, x.progress())
                for x, label in ((a, "A"), (b, "B"))
                if x.status != Status.DONE
            ],
            fig=figures.comparison(f"A: {a.name}", f"B: {b.name}", pairs),
            controllers=[
                (a, (a.resolved_config or a.config).get("controller", {})),
                (b, (b.resolved_config or b.config).get("controller", {})),
            ],
        )
    return render(request, "assessments/compare.html", context)
