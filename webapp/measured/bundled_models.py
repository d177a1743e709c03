"""The bundled system types as system models of a site, so a trend of a bundled plant can be
uploaded, mapped and calibrated without uploading its FMU: the type's FMU is stored once per
site and type as a SystemModel that names the type (``system_type``), which keeps the type's
loop and operating boundaries for an assessment on it and on its calibrated versions."""

from __future__ import annotations

from django.core.files import File

from assessment.fmi import bundled
from models.registry import list_system_types, system_type
from webapp.assessments.fmus import store_fmu
from webapp.assessments.models import SystemModel


def offered() -> list[tuple[str, str]]:
    """(name, title) of every bundled system type whose model is a bundled FMU."""
    out = []
    for t in list_system_types():
        name = t["name"] if isinstance(t, dict) else str(t)
        if (system_type(name).get("system") or {}).get("model"):
            out.append((name, (t.get("title") if isinstance(t, dict) else None) or name))
    return out


def model_for_type(site, name: str, user) -> SystemModel:
    """The site's system model of bundled type ``name``: the one stored before, else the
    type's FMU stored now. KeyError for a name that is not offered."""
    titles = dict(offered())
    if name not in titles:
        raise KeyError(name)
    stored = SystemModel.objects.filter(site=site, system_type=name, parent__isnull=True).first()
    if stored is not None:
        return stored
    library_model = system_type(name)["system"]["model"]
    path = bundled.fmu_path(library_model)
    with path.open("rb") as fh:
        model = store_fmu(
            site,
            titles[name],
            File(fh, name=f"{library_model}.fmu"),
            user,
            description=f"the bundled system type {name}",
        )
    model.system_type = name
    model.save(update_fields=["system_type"])
    return model
