"""The reading pages: dashboard and its progress, an assessment's results, a scenario's step
response, the printable report, and two assessments compared."""

from __future__ import annotations

import json

from django.contrib.auth.decorators import login_required
from django.http import HttpResponse, JsonResponse
from django.shortcuts import get_object_or_404, render
from django.views.decorators.http import require_GET

from assessment.report import narrative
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


def default_scenario(rows, summary):
    """The scenario whose step response the page opens with: the worst case, else the first."""
    worst = summary.get("worst_cases") or []
    by_index = {r.index: r for r in rows}
    for i in worst:
        if i in by_index and by_index[i].outcome.counted:
            return by_index[i]
    ok = [r for r in rows if r.outcome.counted and r.eta is not None]
    if ok:
        return min(ok, key=lambda r: r.eta)
    return rows[0] if rows else None


def _step_figure(a: Assessment, row: ScenarioResult) -> str:
    """The step-response figure (JSON) of one stored scenario, from its preview."""
    return figures.figure_json(
        figures.step_response(
            results.scenario_dict(row, trajectories="preview", summary=a.summary),
            a.resolved_config,
            y_unit=systems.y_unit(a),
        )
    )


def _eta_scenarios_figure(a: Assessment, scenarios: list[dict]) -> str:
    return figures.figure_json(
        figures.eta_over_scenarios(scenarios, a.parameter_names, axis_titles=systems.axis_titles(a))
    )


def _detail_figures(a: Assessment, rows, scenarios: list[dict], summary: dict) -> dict:
    """The results page's figures: eta over the parameters and the scenarios, and the step
    response of the scenario it opens with."""
    if not scenarios:
        return {}
    figs = {
        "eta_params": figures.figure_json(figures.eta_over_parameters(scenarios)),
        "eta_scenarios": _eta_scenarios_figure(a, scenarios),
    }
    first = default_scenario(rows, summary)
    if first is not None:
        full = ScenarioResult.objects.only(*FIGURE_FIELDS).get(pk=first.pk)
        figs["step"] = _step_figure(a, full)
        figs["step_index"] = first.index
    return figs


def _results_table(a: Assessment, rows, kpi_names, index_kpi: str, summary: dict):
    """The columns of the scenario table and its rows as HTML (worst cases and verified
    scenarios marked)."""
    worst = set(summary.get("worst_cases") or [])
    verification = {
        v["index"]: v for v in ((summary.get("verification") or {}).get("scenarios") or [])
    }
    units = systems.units_of(a)
    columns = table.columns(
        a.parameter_names,
        kpi_names,
        index_kpi,
        verified=bool(verification),
        y_unit=systems.y_unit(a, units),
        units=units,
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
    columns, table_html = _results_table(a, rows, kpi_names, index_kpi, summary)
    document = {
        "config": a.resolved_config or a.config,
        "scenarios": scenarios,
        "summary": a.summary,
        "parameter_names": a.parameter_names,
    }
    return render(
        request,
        "assessments/detail.html",
        {
            "bound_caveat": narrative.bound_caveat(summary.get("suggestion"), document["config"]),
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
            "figs": _detail_figures(a, rows, scenarios, summary),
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
    figs = {}
    if scenarios and summary:
        figs["eta_scenarios"] = _eta_scenarios_figure(a, scenarios)
        first = default_scenario(rows, summary)
        if first is not None:
            figs["step"] = _step_figure(a, ScenarioResult.objects.get(pk=first.pk))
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
            fig=figures.figure_json(figures.comparison(f"A: {a.name}", f"B: {b.name}", pairs)),
            controllers=[
                (a, (a.resolved_config or a.config).get("controller", {})),
                (b, (b.resolved_config or b.config).get("controller", {})),
            ],
        )
    return render(request, "assessments/compare.html", context)
