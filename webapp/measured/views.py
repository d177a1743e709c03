"""The measured data's pages: trends (upload, what was detected, mapping), their measured step
responses with KPIs and before/after, calibrations (start, progress, fit) and model versions.
The rules live in trendfile, steps and calibrations; these views only call them."""

from __future__ import annotations

import json

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.http import JsonResponse
from django.shortcuts import redirect, render
from django.urls import reverse
from django.utils import timezone
from django.views.decorators.http import require_GET, require_POST

from assessment.advice import kpi
from assessment.errors import LoopcheckError
from assessment.report import labels
from models.registry import list_system_types
from webapp.assessments.figures import figure_json
from webapp.assessments.models import SystemModel
from webapp.assessments.uploads import UploadError
from webapp.measured import bundled_models, calibrations, clock, forms, replays, steps, trendfile
from webapp.measured.access import calibration_for, engineer_site, trend_for
from webapp.measured.models import Calibration, CalibrationStatus, Trend
from webapp.sites import access
from webapp.sites.models import Role


def _render(request, site, template: str, context: dict, status: int = 200):
    """The page with its times in the site's time zone (named on the page as ``zone``)."""
    zone = clock.zone_of(site)
    with timezone.override(zone):
        return render(request, template, {**context, "zone": zone.key}, status=status)


@login_required
@require_GET
def index(request):
    return render(
        request,
        "measured/index.html",
        {
            "trends": access.visible(
                Trend.objects.select_related("site", "system_model"), request.user
            )[:200],
            "calibrations": access.visible(
                Calibration.objects.select_related("trend"), request.user
            )[:200],
            "versions": access.visible(
                SystemModel.objects.filter(parent__isnull=False).select_related("parent"),
                request.user,
            )[:200],
            "engineer_sites": access.sites_of(request.user, role=Role.ENGINEER),
        },
    )


@login_required
def trend_upload(request):
    site = engineer_site(request.user, request.POST.get("site") or request.GET.get("site"))
    models = SystemModel.objects.filter(site=site)
    form = forms.TrendUploadForm(
        request.POST or None,
        request.FILES or None,
        models=models,
        types=bundled_models.offered(),
        initial={"timezone": site.timezone, "temperature_unit": site.temperature_unit},
    )
    if request.method == "POST" and form.is_valid():
        try:
            options = trendfile.options_of(form.options())
            model = form.cleaned_data["system_model"] or bundled_models.model_for_type(
                site, form.cleaned_data["system_type"], request.user
            )
            trend = trendfile.store_trend(
                site,
                model,
                form.cleaned_data["name"],
                form.cleaned_data["file"],
                request.user,
                options=options,
            )
        except (UploadError, ValueError, LoopcheckError) as exc:
            form.add_error("file", getattr(exc, "message", None) or str(exc))
        else:
            messages.success(request, f"{trend.name} was read and stored.")
            return redirect("measured-trend", pk=trend.pk)
    return _render(request, site, "measured/upload.html", {"form": form, "site": site})


def _variable_choices(trend: Trend) -> list[dict]:
    return [
        v
        for v in trend.system_model.model_info.get("variables", [])
        if v.get("causality") in ("input", "output", "local")
    ]


@login_required
@require_GET
def trend_detail(request, pk: int):
    trend = trend_for(request.user, pk)
    return _render(
        request,
        trend.site,
        "measured/trend.html",
        {
            "trend": trend,
            "rows": forms.mapping_rows(trend),
            "variables": _variable_choices(trend),
            "can_edit": access.can_edit(request.user, trend.site_id),
            "calibrations": trend.calibrations.all()[:50],
        },
    )


@login_required
@require_POST
def trend_mapping(request, pk: int):
    trend = trend_for(request.user, pk, edit=True)
    mapping = forms.mapping_from_post(trend, request.POST)
    issues = trendfile.set_mapping(trend, mapping)
    for message in issues.values():
        messages.error(request, message)
    if issues:
        return redirect("measured-trend", pk=trend.pk)
    messages.success(request, f"The mapping of {len(mapping)} point(s) was stored.")
    return redirect("measured-trend", pk=trend.pk)


@login_required
@require_POST
def trend_options(request, pk: int):
    """Read the trend again with the points logged on change of value as posted."""
    trend = trend_for(request.user, pk, edit=True)
    cov = request.POST.get("change_of_value", "")
    try:
        trendfile.set_options(trend, {"change_of_value": cov})
    except (ValueError, trendfile.TrendError) as exc:
        messages.error(request, getattr(exc, "message", None) or str(exc))
    else:
        declared = ", ".join(trend.options["change_of_value"]) or "none"
        messages.success(
            request, f"Read again with the points logged on change of value: {declared}."
        )
    return redirect("measured-trend", pk=trend.pk)


@login_required
@require_GET
def trend_steps(request, pk: int):
    trend = trend_for(request.user, pk)
    shown = {
        **steps.DEFAULT_LOOP,
        **steps.DEFAULT_CONTROLLER,
        **{k: v for k, v in request.GET.items() if v},
    }
    context = {
        "trend": trend,
        "points": trend.points(),
        "loop": None,
        "error": None,
        "shown": shown,
    }
    others = access.visible(Trend.objects.exclude(pk=trend.pk), request.user).filter(
        system_model__sha256=trend.system_model.sha256
    )
    context["others"] = others
    if request.GET.get("r"):
        try:
            loop = steps.loop_of(trend, request.GET)
            page = steps.steps_page(trend, loop)
            series, found = page.series, page.steps
        except (ValueError, LoopcheckError) as exc:
            context["error"] = getattr(exc, "message", None) or str(exc)
        else:
            context.update(loop=loop, steps=found, kpi_names=kpi.ALL_NAMES, total=page.total)
            context["unit"] = found[0]["unit"] if found else None
            context["difference_unit"] = found[0]["difference_unit"] if found else None
            zone = clock.zone_of(trend.site)
            context["figures"] = [
                figure_json(steps.step_figure(series, _at(s, zone), loop)) for s in found[:20]
            ]
            other = others.filter(pk=request.GET.get("compare") or 0).first()
            if other is not None:
                context["other"] = other
                context["comparison"] = _compare(trend, other, loop, context)
    shown_unit = context.get("difference_unit")
    context["kpi_labels"] = {n: labels.kpi_label(n, shown_unit) for n in kpi.ALL_NAMES}
    context["system_types"] = list_system_types()
    context["replay_fields"] = {
        k: shown[k] for k in (*steps.DEFAULT_LOOP, *steps.DEFAULT_CONTROLLER) if shown[k] != ""
    }
    return _render(request, trend.site, "measured/steps.html", context)


@login_required
@require_GET
def trend_replay(request, pk: int):
    """One measured step (?step=N of the steps page's loop) replayed on the trend's model."""
    trend = trend_for(request.user, pk)
    context = {"trend": trend, "error": None, "kpi_names": kpi.ALL_NAMES}
    context["kpi_labels"] = {n: labels.kpi_label(n) for n in kpi.ALL_NAMES}
    context["back"] = request.GET.urlencode()
    try:
        loop = steps.loop_of(trend, request.GET)
        controller = steps.controller_of(request.GET)
        n = steps.step_number(request.GET.get("step"))
        step = steps.step_at(steps.steps_page(trend, loop, offset=max(n, 0), limit=1), n)
    except (ValueError, trendfile.TrendError, LoopcheckError) as exc:
        context["error"] = getattr(exc, "message", None) or str(exc)
        return _render(request, trend.site, "measured/replay.html", context, status=400)
    context.update(loop=loop, step=step, controller=controller)
    # A worker simulates, never this process: the page waits for it (replay.html reloads).
    outcome = replays.ask(trend, loop, controller, n)
    if outcome["state"] == replays.RUNNING:
        context["running"] = True
        return _render(request, trend.site, "measured/replay.html", context, status=202)
    if outcome["state"] == replays.FAILED:
        context["error"] = outcome["error"]
        return _render(request, trend.site, "measured/replay.html", context, status=400)
    result = outcome["result"]
    # The replay gives y in the unit the user sees it in (result["unit"]), u in %.
    units = {**steps.replay_units(trend, controller), "u": "%"}
    if result.get("unit"):
        units["y"] = result["unit"]
    zoned = _at(step, clock.zone_of(trend.site))
    context.update(
        result=result, figure=figure_json(steps.replay_figure(result, loop, zoned, units))
    )
    return _render(request, trend.site, "measured/replay.html", context)


def _at(step: dict, zone) -> dict:
    """The step with its time in the site's time zone, for a figure's title."""
    return {**step, "time": clock.local(step["time"], zone)}


def _compare(trend, other, loop, context) -> list[dict] | None:
    try:
        before = steps.measured_steps(trend, loop, limit=steps.MAX_COMPARED)[1]
        unit = before[0]["unit"] if before else None
        after = steps.measured_steps(other, loop, limit=steps.MAX_COMPARED, unit=unit)[1]
    except (ValueError, LoopcheckError) as exc:
        context["error"] = f"{other.name}: {getattr(exc, 'message', None) or exc}"
        return None
    return steps.before_after(before, after)


@login_required
def calibration_new(request, pk: int):
    trend = trend_for(request.user, pk, edit=True)
    known = trendfile.variables(trend.system_model)
    parameters = [
        v for v in known.values() if v.get("causality") == "parameter" and v.get("type") == "Real"
    ]
    context = {
        "trend": trend,
        "parameters": parameters,
        **forms.form_rows(trend, request.POST),
        "post": request.POST,
        "issues": [],
    }
    if request.method == "POST":
        request_, errors = forms.request_from_post(trend, request.POST)
        issues = errors or [
            f"{i.pointer or '/'}: {i.message}" for i in calibrations.check(trend, request_)
        ]
        if not issues:
            calibration = calibrations.start(trend, request_, request.user)
            messages.success(request, f"{calibration.name} was queued.")
            return redirect("measured-calibration", pk=calibration.pk)
        context["issues"] = issues
    return _render(request, trend.site, "measured/calibrate.html", context)


@login_required
@require_GET
def calibration_detail(request, pk: int):
    calibration = calibration_for(request.user, pk)
    result = calibration.result or {}
    return _render(
        request,
        calibration.site,
        "measured/calibration.html",
        {
            "c": calibration,
            "result": result,
            "recovery": calibrations.recovery(result) if result else [],
            "screening": calibrations.screening(result) if result else [],
            "active": calibration.status in (CalibrationStatus.QUEUED, CalibrationStatus.RUNNING),
            "can_edit": access.can_edit(request.user, calibration.site_id),
            "request_json": json.dumps(calibration.request, indent=2),
        },
    )


@login_required
@require_GET
def calibration_progress(request, pk: int):
    c = calibration_for(request.user, pk)
    return JsonResponse({"id": c.pk, "status": c.status, "error": c.error, **c.progress})


@login_required
@require_POST
def calibration_version(request, pk: int):
    calibration = calibration_for(request.user, pk, edit=True)
    try:
        version = calibrations.store_version(calibration, request.user)
    except ValueError as exc:
        messages.error(request, str(exc))
        return redirect("measured-calibration", pk=calibration.pk)
    messages.success(request, f"{version.name} was stored as model version {version.version}.")
    return redirect(reverse("measured-calibration", args=[calibration.pk]))


@login_required
@require_POST
def calibration_cancel(request, pk: int):
    calibration = calibration_for(request.user, pk, edit=True)
    if calibrations.cancel(calibration):
        messages.success(request, f"{calibration.name} was cancelled.")
    else:
        messages.error(request, f"{calibration.name} is {calibration.status}: nothing to cancel.")
    return redirect("measured-calibration", pk=calibration.pk)
