"""Uploaded measured series: checked and stored like FMUs, named by id in a config.

A csv input function of a web config gives ``"series": <id>``; ``sources.engine_config``
fills in where the file is stored. The pages here upload a series and show what it holds.
"""

from __future__ import annotations

import json

from django import forms
from django.conf import settings
from django.contrib.auth.decorators import login_required
from django.core.files import File
from django.shortcuts import get_object_or_404, render
from django.views.decorators.http import require_GET

from assessment.signals import MAX_CSV_BYTES
from webapp.assessments import blobs
from webapp.assessments.models import SeriesFile
from webapp.assessments.uploads import check_series, received
from webapp.sites import access
from webapp.sites.models import Site


class SeriesForm(forms.Form):
    name = forms.CharField(max_length=200, required=False, help_text="Default: the file's name.")
    description = forms.CharField(required=False, widget=forms.Textarea(attrs={"rows": 2}))
    file = forms.FileField(label="csv file with a header row")


def store_series(site: Site, name: str, uploaded, user, *, description: str = "") -> SeriesFile:
    """Check an uploaded csv series and store it as a SeriesFile of ``site`` (UploadError if
    refused: larger than MAX_SERIES_BYTES or the engine's MAX_CSV_BYTES, or not a csv series
    the engine can read)."""
    with received(
        uploaded,
        max_bytes=min(settings.MAX_SERIES_BYTES, MAX_CSV_BYTES),
        folder=settings.MEDIA_ROOT,
        suffix=".csv",
        default_name="series.csv",
    ) as got:
        info = check_series(got.path, name=got.filename)
        series = SeriesFile(
            site=site,
            name=name or got.filename,
            description=description,
            original_filename=got.filename,
            sha256=got.sha256,
            size_bytes=got.size_bytes,
            columns=list(info.columns),
            n_rows=info.n_rows,
            uploaded_by=user,
        )
        with open(got.path, "rb") as fh:
            series.file.save(f"{got.sha256}.csv", File(fh), save=False)
        series.save()
        blobs.store(got.sha256, got.path)  # in the database too: other hosts read it there
        return series


@login_required
def series_upload(request):
    from webapp.assessments.views import upload_page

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
