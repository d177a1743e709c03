"""Run an assessment again with its suggested PID: a clone whose controller holds the
suggestion, started at once, to compare with the original."""

from __future__ import annotations

import copy

from webapp.assessments import workflow
from webapp.assessments.models import Assessment


def suggested_controller(assessment: Assessment) -> dict | None:
    """The controller of the config with the suggestion in its own terms (Kp, Ti, Td of a
    built-in PID; Xp, Tn, Tv of a controller FMU parameterised so), or None when there is no
    suggestion or the controller does not take PID parameters."""
    suggestion = (assessment.summary or {}).get("suggestion")
    if not suggestion or not suggestion.get("recommended"):
        return None  # keep the tested controller: nothing to re-run with
    controller = copy.deepcopy((assessment.config or {}).get("controller") or {"type": "pid"})
    kind = controller.get("type", "pid")
    if kind == "pid":
        controller.update(
            kp=float(suggestion["kp"]),
            ti=None if suggestion.get("ti") is None else float(suggestion["ti"]),
            td=float(suggestion.get("td") or 0.0),
        )
        return controller
    params = controller.get("parameters") or {}
    vendor = suggestion.get("vendor") or {}
    if kind == "fmu" and "Xp" in params and "Tn" in params and vendor.get("xp") is not None:
        params = dict(params, Xp=float(vendor["xp"]), Tn=float(vendor.get("tn") or 0.0))
        if "Tv" in params:
            params["Tv"] = float(vendor.get("tv") or 0.0)
        controller["parameters"] = params
        return controller
    return None


def start_with_suggestion(assessment: Assessment, *, user) -> Assessment | None:
    """A new assessment like ``assessment`` with the suggested controller, started; None when
    there is nothing to apply (see :func:`suggested_controller`)."""
    controller = suggested_controller(assessment)
    if controller is None:
        return None
    config = copy.deepcopy(assessment.config)
    config["controller"] = controller
    name = f"{assessment.name} (suggested PID)"[:200]
    config["name"] = name
    copy_ = Assessment.objects.create(
        site=assessment.site,
        name=name,
        system_model=assessment.system_model,
        config=config,
        created_by=user,
        cloned_from=assessment,
    )
    workflow.start(copy_)
    return copy_
