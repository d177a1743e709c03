"""The upload pages and what an upload holds: system models (FMUs) and measured series."""

from __future__ import annotations

import json

from django.conf import settings
from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.shortcuts import get_object_or_404, redirect, render
from django.views.decorators.http import require_GET

from assessment.doe.signals import MAX_CSV_BYTES
from webapp.assessments.fmus import store_fmu
from webapp.assessments.forms import SeriesForm, SystemModelForm
from webapp.assessments.models import SeriesFile, SystemModel
from webapp.assessments.series import store_series
from webapp.assessments.uploads import UploadError
from webapp.assessments.views.lookups import requested_site
from webapp.sites import access


def upload_page(request, form_class, store, template: str, detail: str, **context):
    """The upload form of a site where the user is an engineer: ``store(site, name, file,
    user, description=...)`` checks and stores; then the object's ``detail`` page."""
    site = requested_site(request)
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


@login_required
def system_model_upload(request):
    return upload_page(
        request, SystemModelForm, store_fmu, "system_models/upload.html", "system-model"
    )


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


@login_required
def series_upload(request):
    limit = min(settings.MAX_SERIES_BYTES, MAX_CSV_BYTES) / 1024**2
    return upload_page(
        request, SeriesForm, store_series, "series/upload.html", "series", limit_mb=limit
    )


@login_required
@require_GET
def series_detail(request, pk: int):
    series = get_object_or_404(
        access.visible(SeriesFile.objects.select_related("site"), request.user), pk=pk
    )
    example = {
        "function": "csv",
        "series": series.pk,
        "time_column": series.columns[0] if series.columns else "time",
        "column": series.columns[1] if len(series.columns) > 1 else "",
    }
    return render(
        request, "series/detail.html", {"series": series, "example": json.dumps(example, indent=2)}
    )
