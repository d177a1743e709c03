"""The pages: dashboard, system models, new/edit assessment, results, compare, report."""

from __future__ import annotations

import copy
import json

from django.conf import settings
from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied
from django.core.files import File
from django.http import Http404, HttpResponse, JsonResponse
from django.shortcuts import get_object_or_404, redirect, render
from django.urls import reverse
from django.views.decorators.http import require_GET, require_POST

from assessment import narrative, proposals
from assessment.errors import ConfigIssue
from webapp.assessments import (
    blobs,
    comparison,
    configform,
    figures,
    rerun,
    results,
    sources,
    systems,
    table,
    workflow,
)
from webapp.assessments.forms import JsonConfigForm, SystemModelForm
from webapp.assessments.models import (
    ACTIVE_STATUSES,
    Assessment,
    ScenarioResult,
    SeriesFile,
    Status,
    SystemModel,
)
from webapp.assessments.uploads import UploadError, check_fmu, received
from webapp.sites import access
from webapp.sites.models import Role, Site

# --------------------------------------------------------------------------- access helpers


def visible_assessment(request, pk: int) -> Assessment:
    """The assessment if the user belongs to its site; 404 otherwise (ids do not leak)."""
    qs = access.visible(Assessment.objects.select_related("site", "system_model"), request.user)
    return get_object_or_404(qs, pk=pk)


def editable_assessment(request, pk: int) -> Assessment:
    """As ``visible_assessment``, and 403 unless the user is an engineer of its site."""
    a = visible_assessment(request, pk)
    if not access.can_edit(request.user, a.site_id):
        raise PermissionDenied("viewers can read but not change assessments")
    return a


def engineer_site(request, site_id) -> Site:
    """A site where the user is an engineer (404 if not a member, 403 if a viewer)."""
    sites = access.sites_of(request.user)
    site = get_object_or_404(sites, pk=site_id) if site_id else None
    if site is None:
        own = list(access.sites_of(request.user, role=Role.ENGINEER)[:2])
        if not own:
            raise PermissionDenied("only engineers of a site create assessments and upload models")
        if len(own) != 1:
            raise Http404("choose a site")
        site = own[0]
    if not access.can_edit(request.user, site):
        raise PermissionDenied("only engineers of this site can do this")
    return site


# --------------------------------------------------------------------------- dashboard


@login_required
@require_GET
def dashboard(request):
    assessments = list(
        access.visible(Assessment.objects.select_related("site", "system_model"), request.user)[
            :200
        ]
    )
    counts = _result_counts(assessments)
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


def _result_counts(assessments) -> dict[int, int]:
    from django.db.models import Count

    ids = [a.pk for a in assessments]
    return dict(
        ScenarioResult.objects.filter(assessment_id__in=ids)
        .values("assessment_id")
        .annotate(n=Count("id"))
        .values_list("assessment_id", "n")
    )


@login_required
@require_GET
def progress(request):
    """Progress of the visible assessments named in ?ids=1,2,3 (all active ones when absent)."""
    qs = access.visible(Assessment.objects.all(), request.user)
    ids = [int(x) for x in request.GET.get("ids", "").split(",") if x.strip().isdigit()]
    qs = qs.filter(pk__in=ids) if ids else qs.filter(status__in=ACTIVE_STATUSES)
    items = list(qs[:500])
    counts = _result_counts(items)
    return JsonResponse({"assessments": [a.progress(counts.get(a.pk, 0)) for a in items]})


# --------------------------------------------------------------------------- system models


@login_required
def system_model_upload(request):
    return upload_page(
        request, SystemModelForm, store_upload, "system_models/upload.html", "system-model"
    )


def upload_page(request, form_class, store, template: str, detail: str, **context):
    """The upload form of a site where the user is an engineer: ``store(site, name, file,
    user, description=...)`` checks and stores; then the object's ``detail`` page."""
    site = engineer_site(request, request.POST.get("site") or request.GET.get("site"))
    form = form_class(request.POST or None, request.FILES or None)
    if request.method == "POST" and form.is_valid():
        try:
            stored = store(
                site,
                form.cleaned_data["name"],
                form.cleaned_data["file"],
                request.user,
                description=form.cleaned_data.get("description", ""),
            )
        except UploadError as exc:
            form.add_error("file", exc.message)
        else:
            messages.success(request, f"{stored.name} was checked and stored.")
            return redirect(detail, pk=stored.pk)
    return render(request, template, {"form": form, "site": site, **context})


def store_upload(site: Site, name: str, uploaded, user, *, description: str = "") -> SystemModel:
    """Check an uploaded FMU and store it as a SystemModel of ``site`` (UploadError if refused)."""
    with received(
        uploaded,
        max_bytes=settings.MAX_UPLOAD_BYTES,
        folder=settings.MEDIA_ROOT,
        suffix=".fmu",
        default_name="model.fmu",
    ) as got:
        checked = check_fmu(got.path, sha256=got.sha256, size_bytes=got.size_bytes)
        model = SystemModel(
            site=site,
            name=name or checked.info.get("model_name") or "FMU",
            description=description,
            original_filename=got.filename,
            sha256=got.sha256,
            size_bytes=got.size_bytes,
            fmi_version=checked.info.get("fmi_version", ""),
            model_name=checked.info.get("model_name", ""),
            model_info=checked.info,
            warnings=checked.warnings,
            uploaded_by=user,
        )
        with open(got.path, "rb") as fh:
            model.file.save(f"{got.sha256}.fmu", File(fh), save=False)
        model.save()
        blobs.store(got.sha256, got.path)  # in the database too: other hosts read it there
        return model


@login_required
@require_GET
def system_model_detail(request, pk: int):
    model = get_object_or_404(
        access.visible(SystemModel.objects.select_related("site"), request.user), pk=pk
    )
    info = model.model_info
    variables = info.get("variables", [])
    groups = [
        ("Inputs", [v for v in variables if v.get("causality") == "input"]),
        ("Outputs", [v for v in variables if v.get("causality") == "output"]),
        (
            "Parameters",
            [v for v in variables if v.get("causality") in ("parameter", "structuralParameter")],
        ),
    ]
    return render(
        request,
        "system_models/detail.html",
        {
            "model": model,
            "groups": groups,
            "can_edit": access.can_edit(request.user, model.site_id),
        },
    )


# --------------------------------------------------------------------------- new / edit


def _user_config(config: dict, choice: systems.SystemChoice) -> dict:
    """The config as stored: the system names the type or leaves the uploaded FMU implicit."""
    config = copy.deepcopy(config)
    system = config.get("system")
    if choice.system_model is not None:
        system = {"type": system} if isinstance(system, str) else dict(system or {})
        system.pop("fmu", None)
        system.pop("model", None)
        if not system.get("type"):
            system.pop("type", None)
        config["system"] = system
    elif choice.library_model:
        system = {"type": system} if isinstance(system, str) else dict(system or {})
        system.pop("fmu", None)
        system["model"] = choice.library_model
        config["system"] = system
    elif choice.type_name:
        if isinstance(system, dict):
            system = dict(system)
            system["type"] = choice.type_name
            config["system"] = system
        else:
            config["system"] = choice.type_name
    return config


def _save(
    request, instance: Assessment | None, site: Site, choice: systems.SystemChoice, config: dict
) -> Assessment:
    a = instance or Assessment(site=site, created_by=request.user)
    a.site = site
    a.system_model = choice.system_model
    a.config = config
    a.name = str(config.get("name") or "Assessment")[:200]
    a.save()
    if request.POST.get("run"):
        workflow.start(a)
        messages.success(request, f"{a.name} was started.")
    else:
        messages.success(request, f"{a.name} was saved as a draft.")
    return a


def _site_and_choice(request, instance: Assessment | None):
    if instance is not None:
        site = instance.site
        key = request.GET.get("system") or systems.key_of(instance)
    else:
        site = engineer_site(request, request.POST.get("site") or request.GET.get("site"))
        key = request.POST.get("system") or request.GET.get("system") or ""
    site_models = SystemModel.objects.filter(site=site)
    choice = systems.resolve(key, site_models) if key else None
    return site, site_models, choice


@login_required
def assessment_new(request):
    return _assessment_form(request, None)


@login_required
def assessment_edit(request, pk: int):
    a = editable_assessment(request, pk)
    if a.is_active:
        messages.error(request, "A running assessment cannot be edited; cancel it or clone it.")
        return redirect("assessment", pk=a.pk)
    return _assessment_form(request, a)


def _assessment_form(request, instance: Assessment | None):
    site, site_models, choice = _site_and_choice(request, instance)
    context = {
        "site": site,
        "instance": instance,
        "choices": systems.choices(site_models),
        "choice": choice,
        "engineer_sites": access.sites_of(request.user, role=Role.ENGINEER),
    }
    if choice is None:
        return render(request, "assessments/form.html", context)
    if instance is not None and systems.key_of(instance) == choice.key:
        base = copy.deepcopy(instance.config)
    else:
        base = systems.starter_config(choice)
    full = configform.full_config(base)
    inputs, outputs = choice.inputs, choice.outputs
    for name in (configform.get_at(full, "/system/u"), configform.get_at(full, "/system/r")):
        if name and name not in inputs:
            inputs = inputs + [name]
    if configform.get_at(full, "/system/y") and full["system"]["y"] not in outputs:
        outputs = outputs + [full["system"]["y"]]
    data = request.POST if request.method == "POST" else None
    form = configform.ConfigForm(
        data, outputs=outputs, inputs=inputs, initial=configform.ConfigForm.initial_from(full)
    )
    setpoint_spec = configform.get_at(full, "/doe/setpoint") or {}
    kept_csv = []
    disturbances = configform.get_at(full, "/doe/disturbances") or []
    editable_z = [d for d in disturbances if d.get("function") in configform.EDITABLE_FUNCTIONS]
    kept_csv = [d for d in disturbances if d.get("function") not in configform.EDITABLE_FUNCTIONS]
    setpoint = configform.SignalForm(
        data, prefix="sp", initial=configform.SignalForm.initial_for(setpoint_spec)
    )
    zset = configform.DisturbanceFormSet(
        data,
        prefix="z",
        initial=[configform.SignalForm.initial_for(d) for d in editable_z],
        form_kwargs={"variables": inputs},
    )
    setpoint_editable = setpoint_spec.get("function", "step") in configform.EDITABLE_FUNCTIONS
    context.update(
        form=form,
        setpoint=setpoint,
        setpoint_editable=setpoint_editable,
        zset=zset,
        kept=kept_csv,
        signal_parameters=json.dumps(configform.signal_parameters()),
        unplaced=[],
        far=proposals.far_ranges(full, systems.variables_of(choice)),
    )
    if request.method != "POST":
        return render(request, "assessments/form.html", context)
    # Every box is checked in one pass: the forms first, then the engine on the config built
    # from the boxes that read as values; the page lists every problem at once.
    forms_ok = [form.is_valid(), setpoint.is_valid(), zset.is_valid()]
    config = copy.deepcopy(base)
    form.apply(config)
    if setpoint_editable:
        configform.set_at(config, "/doe/setpoint", setpoint.spec())
    rows = [
        f
        for f in zset.forms
        if getattr(f, "cleaned_data", None) and not f.cleaned_data.get("DELETE") and not f.is_blank
    ]
    for i, f in enumerate(rows):
        f.set_pointer(f"/doe/disturbances/{i}")
    configform.set_at(config, "/doe/disturbances", [f.spec() for f in rows] + kept_csv)
    config = _user_config(config, choice)
    context["far"] = proposals.far_ranges(config, systems.variables_of(choice))
    issues = sources.validate(config, site_id=site.pk, system_model=choice.system_model)
    if issues or not all(forms_ok):
        context["unplaced"] = configform.place_issues(issues, [form, setpoint, *rows])
        context["error_summary"] = configform.error_summary([form, setpoint, *zset.forms])
        context["n_problems"] = len(context["error_summary"]) + len(context["unplaced"])
        return render(request, "assessments/form.html", context)
    for pointer, message in context["far"]:
        messages.warning(request, f"{pointer}: {message}")
    a = _save(request, instance, site, choice, config)
    return redirect("assessment", pk=a.pk)


@login_required
def assessment_json(request, pk: int | None = None):
    """Edit as JSON: the same config, the same validation, errors listed by pointer."""
    instance = editable_assessment(request, pk) if pk is not None else None
    if instance is not None and instance.is_active:
        messages.error(request, "A running assessment cannot be edited; cancel it or clone it.")
        return redirect("assessment", pk=instance.pk)
    if instance is not None:
        site = instance.site
    else:
        site = engineer_site(request, request.POST.get("site") or request.GET.get("site"))
    site_models = SystemModel.objects.filter(site=site)
    initial_text = json.dumps(instance.config if instance else systems_example(), indent=2)
    initial_model = instance.system_model_id if instance else None
    form = JsonConfigForm(
        request.POST or None,
        site_models=site_models,
        initial={"config": initial_text, "system_model": initial_model},
    )
    issues: list[ConfigIssue] = []
    if request.method == "POST" and form.is_valid():
        config = form.cleaned_data["config"]
        model = form.cleaned_data.get("system_model")
        choice = (
            systems.SystemChoice(key=f"model:{model.pk}", label=model.name, system_model=model)
            if model
            else systems.SystemChoice(key="json", label="")
        )
        issues = sources.validate(config, site_id=site.pk, system_model=choice.system_model)
        if not issues:
            a = _save(request, instance, site, choice, config)
            return redirect("assessment", pk=a.pk)
    return render(
        request,
        "assessments/json.html",
        {
            "form": form,
            "issues": issues,
            "site": site,
            "instance": instance,
            "schema_url": reverse("config-schema"),
        },
    )


def systems_example() -> dict:
    types = systems.system_types()
    if types:
        return systems.starter_config(
            systems.SystemChoice(key="", label=types[0]["name"], type_name=types[0]["name"])
        )
    return {
        "name": "Assessment",
        "system": {"y": "", "u": ""},
        "controller": {"type": "pid", "kp": 1.0, "ti": 300.0},
        "doe": {"setpoint": {"function": "step", "initial": 0.0, "final": 1.0}},
    }


@login_required
@require_GET
def config_schema(request):
    from assessment.config import schema

    return JsonResponse(schema())


# --------------------------------------------------------------------------- actions


@login_required
@require_POST
def assessment_action(request, pk: int, action: str):
    a = editable_assessment(request, pk)
    if action == "start" or action == "resume":
        try:
            workflow.start(a, resume=action == "resume")
        except workflow.WorkflowError as exc:
            messages.error(request, str(exc))
        else:
            messages.success(request, f"{a.name} was started.")
        return redirect("assessment", pk=a.pk)
    if action == "cancel":
        if workflow.cancel(a):
            messages.success(request, f"{a.name} was cancelled.")
        return redirect("assessment", pk=a.pk)
    if action == "clone":
        copy_ = workflow.clone(a, user=request.user)
        messages.success(
            request, f"Cloned as draft '{copy_.name}': change what you need and run it."
        )
        return redirect("assessment-edit", pk=copy_.pk)
    if action == "rerun-suggested":
        try:
            copy_ = rerun.start_with_suggestion(a, user=request.user)
        except workflow.WorkflowError as exc:
            messages.error(request, str(exc))
            return redirect("assessment", pk=a.pk)
        if copy_ is None:
            messages.error(request, "There is no suggestion this controller can take.")
            return redirect("assessment", pk=a.pk)
        messages.success(request, f"'{copy_.name}' runs with the suggested PID.")
        return redirect(f"{reverse('compare')}?a={a.pk}&b={copy_.pk}")
    if action == "delete":
        if a.is_active:
            messages.error(request, "Cancel the assessment before deleting it.")
            return redirect("assessment", pk=a.pk)
        a.delete()
        messages.success(request, "The assessment was deleted.")
        return redirect("dashboard")
    raise Http404("unknown action")


# --------------------------------------------------------------------------- results


def _table_rows(a: Assessment):
    rows = list(results.light_rows(a))
    names = results.kpi_names(rows)
    return rows, names


@login_required
@require_GET
def assessment_detail(request, pk: int):
    a = visible_assessment(request, pk)
    rows, kpi_names = _table_rows(a)
    scenarios = [results.scenario_dict(r) for r in rows]
    summary = a.summary or {}
    worst = set(summary.get("worst_cases") or [])
    verification = {
        v["index"]: v for v in ((summary.get("verification") or {}).get("scenarios") or [])
    }
    index_kpi = summary.get("kpi") or ((a.resolved_config or {}).get("kpi") or {}).get(
        "index", "itae"
    )
    figs = {}
    if scenarios:
        figs["eta_params"] = figures.figure_json(figures.eta_over_parameters(scenarios))
        figs["eta_scenarios"] = figures.figure_json(
            figures.eta_over_scenarios(
                scenarios, a.parameter_names, axis_titles=systems.axis_titles(a)
            )
        )
        first = _default_scenario(rows, summary)
        if first is not None:
            full = ScenarioResult.objects.only(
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
            ).get(pk=first.pk)
            figs["step"] = figures.figure_json(
                figures.step_response(
                    results.scenario_dict(full, trajectories="preview"),
                    a.resolved_config,
                    y_unit=systems.y_unit(a),
                )
            )
            figs["step_index"] = first.index
    units = systems.units_of(a)
    y_unit = systems.y_unit(a, units)
    columns = table.columns(
        a.parameter_names,
        kpi_names,
        index_kpi,
        verified=bool(verification),
        y_unit=y_unit,
        units=units,
    )
    table_html = table.rows_html(rows, columns, worst, verification)
    ok_rows = [r for r in rows if r.status == "ok"]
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
            "ok_rows": ok_rows,
            "kpi_names": kpi_names,
            "index_kpi": index_kpi,
            "summary": summary,
            "figs": figs,
            "can_edit": access.can_edit(request.user, a.site_id),
            "config_text": json.dumps(a.config, indent=2),
            "failed": [r for r in rows if r.status != "ok"],
            "others": access.visible(
                Assessment.objects.exclude(pk=a.pk).filter(status=Status.DONE), request.user
            )[:50],
        },
    )


def _default_scenario(rows, summary):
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


@login_required
@require_GET
def scenario_figure(request, pk: int, index: int):
    a = visible_assessment(request, pk)
    row = get_object_or_404(ScenarioResult.objects.defer("timeseries"), assessment=a, index=index)
    figure = figures.step_response(
        results.scenario_dict(row, trajectories="preview"),
        a.resolved_config,
        y_unit=systems.y_unit(a),
    )
    return HttpResponse(figures.figure_json(figure), content_type="application/json")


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


def _download(body: str, filename: str, content_type: str) -> HttpResponse:
    response = HttpResponse(body, content_type=f"{content_type}; charset=utf-8")
    response["Content-Disposition"] = f'attachment; filename="{filename}"'
    return response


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
        figs["eta_scenarios"] = figures.figure_json(
            figures.eta_over_scenarios(
                scenarios, a.parameter_names, axis_titles=systems.axis_titles(a)
            )
        )
        first = _default_scenario(rows, summary)
        if first is not None:
            full = ScenarioResult.objects.get(pk=first.pk)
            figs["step"] = figures.figure_json(
                figures.step_response(
                    results.scenario_dict(full, trajectories="preview"),
                    a.resolved_config,
                    y_unit=systems.y_unit(a),
                )
            )
    from webapp.assessments.wording import report_text

    return render(
        request,
        "assessments/report.html",
        {"a": a, "summary": summary, "text": report_text(a), "figs": figs},
    )


@login_required
@require_GET
def report_download(request, pk: int):
    """The engine's self-contained HTML report (plotly inlined, opens offline)."""
    from assessment.report import report_html

    a = visible_assessment(request, pk)
    if a.status != Status.DONE:
        raise Http404("the report exists once the assessment is done")
    html = report_html(results.results_dict(a, trajectories="preview"))
    return _download(html, f"assessment-{a.pk}-report.html", "text/html")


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
            progress_b=b.progress(),
            fig=figures.figure_json(figures.comparison(f"A: {a.name}", f"B: {b.name}", pairs)),
            controllers=[
                (a, (a.resolved_config or a.config).get("controller", {})),
                (b, (b.resolved_config or b.config).get("controller", {})),
            ],
        )
    return render(request, "assessments/compare.html", context)
