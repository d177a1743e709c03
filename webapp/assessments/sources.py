"""The files a config from a page or the API refers to: uploads of its own site, by id.

The server's files are not the engineer's, so such a config names no path. The system's FMU is
the assessment's system model (``system_model``), a controller FMU is a bundled controller, a
measured series is ``"series": <id>`` of a csv input function, an upload of the same site.
Everything else that would become a path is refused with an issue at its JSON pointer. The
command line keeps paths: there the user owns the files.

:func:`engine_config` builds the config the engine runs, with the stored files' paths filled
in; every web config passes through it, before it is saved and again before it runs.
"""

from __future__ import annotations

import copy
from pathlib import PurePath
from typing import Any

from assessment.errors import ConfigError, ConfigIssue
from webapp.assessments import blobs
from webapp.assessments.configform import validate as engine_issues
from webapp.assessments.models import Assessment, SeriesFile
from webapp.assessments.signalrefs import series_id, signal_specs

NO_PATH = "a config from the web names no file"


def path_issues(config: Any) -> list[ConfigIssue]:
    """Every place where ``config`` names a file on the server instead of an upload."""
    # Imported when first used: the controller FMUs' module loads the FMU layer (fmpy,
    # assessment.fmi.fmu), about 270 ms more at the web process's start (measured after the URLs
    # load), which only a config's check needs.
    from assessment.loop.controller_fmu import bundled_controllers

    issues = []
    system = config.get("system") if isinstance(config, dict) else None
    if isinstance(system, dict) and "fmu" in system:
        issues.append(
            ConfigIssue(
                "/system/fmu",
                f"{NO_PATH}: upload the FMU as a system model and choose it (system_model)",
            )
        )
    controller = config.get("controller") if isinstance(config, dict) else None
    if isinstance(controller, dict) and "fmu" in controller:
        known = bundled_controllers()
        if not isinstance(controller["fmu"], str) or controller["fmu"] not in known:
            issues.append(
                ConfigIssue(
                    "/controller/fmu",
                    f"{NO_PATH}: name a bundled controller ({', '.join(known) or 'none built'})",
                )
            )
    for pointer, spec in signal_specs(config):
        if "file" in spec:
            issues.append(
                ConfigIssue(
                    f"{pointer}/file",
                    f"{NO_PATH}: upload the series and give its id in 'series'",
                )
            )
    return issues


def engine_config_of(assessment: Assessment) -> dict:
    """The engine's config of a stored assessment: :func:`engine_config` of its config with
    its site and its system model (ConfigError as there)."""
    return engine_config(
        assessment.config, site_id=assessment.site_id, system_model=assessment.system_model
    )


def engine_config(config: dict, *, site_id: int, system_model=None) -> dict:
    """``config`` with the stored path of ``system_model`` in /system/fmu and of each uploaded
    series in its spec's "file"; ``config`` itself is not changed.

    Raises ConfigError at each pointer that names a path (:func:`path_issues`) or a series that
    is no upload of site ``site_id`` (another site's series looks as if it did not exist).
    """
    issues = path_issues(config)
    engine = copy.deepcopy(config)
    if system_model is not None:
        system = engine.get("system")
        system = {"type": system} if isinstance(system, str) else dict(system or {})
        system.pop("model", None)
        system["fmu"] = blobs.fmu_path(system_model)  # this host's copy
        own = system.get("parameters", {})
        if system_model.parameters and isinstance(own, dict):  # a model version's values
            system["parameters"] = {**system_model.parameters, **own}  # the config's win
        engine["system"] = system
    specs = [(p, s) for p, s in signal_specs(engine) if series_id(s) is not None]
    ids = {series_id(s) for _, s in specs}
    stored = {f.pk: f for f in SeriesFile.objects.filter(site_id=site_id, pk__in=ids)}
    for pointer, spec in specs:
        series = stored.get(series_id(spec))
        if series is None:
            issues.append(
                ConfigIssue(
                    f"{pointer}/series", f"no uploaded series {spec['series']} at this site"
                )
            )
        elif "file" not in spec:  # a path given by the user is refused above
            spec["file"] = blobs.file_path(series, suffix=".csv")
    if issues:
        raise ConfigError(issues)
    return engine


def public_config(assessment) -> dict:
    """The assessment's full config (else the config as written) as results show it: the
    uploaded files named as the engineer knows them (the FMU by its file name, a series by its
    id), not by where the server keeps them."""
    config = copy.deepcopy(assessment.resolved_config or assessment.config)
    system = config.get("system")
    if isinstance(system, dict) and isinstance(system.get("fmu"), str):
        if assessment.system_model_id:
            system["fmu"] = assessment.system_model.original_filename
        else:
            system["fmu"] = PurePath(system["fmu"]).name
    for _, spec in signal_specs(config):
        if series_id(spec) is not None:
            spec.pop("file", None)
    return config


def series_in_use(series) -> bool:
    """True when an assessment of the series' site names it (a re-run would need it)."""
    configs = Assessment.objects.filter(site_id=series.site_id).values_list("config", flat=True)
    return any(
        series_id(spec) == series.pk for config in configs for _, spec in signal_specs(config)
    )


def validate(config: dict, *, site_id: int, system_model=None) -> list[ConfigIssue]:
    """Every problem of a web config: the files it refers to first, then the engine's issues."""
    try:
        engine = engine_config(config, site_id=site_id, system_model=system_model)
    except ConfigError as exc:
        return list(exc.issues)
    return engine_issues(engine)
