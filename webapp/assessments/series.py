"""Uploaded measured series: checked and stored like FMUs, named by id in a config.

A csv input function of a web config gives ``"series": <id>``; ``sources.engine_config``
fills in where the file is stored. Its pages are in ``views.uploads``.
"""

from __future__ import annotations

from django.conf import settings

from assessment.doe.signals import MAX_CSV_BYTES
from webapp.assessments import blobs
from webapp.assessments.models import SeriesFile
from webapp.assessments.uploads import check_series, received
from webapp.sites.models import Site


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
        return blobs.keep(series, got.path, got.sha256, suffix=".csv")
