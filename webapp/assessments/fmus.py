"""Uploaded FMUs: checked (uploads) and stored as a system model of a site, named by id in a
config (``sources.engine_config`` fills in where the file is stored)."""

from __future__ import annotations

from django.conf import settings

from webapp.assessments import blobs
from webapp.assessments.models import SystemModel
from webapp.assessments.uploads import check_fmu, received
from webapp.sites.models import Site


def store_fmu(site: Site, name: str, uploaded, user, *, description: str = "") -> SystemModel:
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
        return blobs.keep(model, got.path, got.sha256, suffix=".fmu")
