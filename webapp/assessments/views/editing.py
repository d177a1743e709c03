"""New and edit: the form of boxes over a config, the same config as JSON, its schema.

Every box is checked in one pass: the forms first, then the engine on the config built from
the boxes that read as values (``sources.validate``); the page lists every problem at once.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.http import JsonResponse
from django.shortcuts import redirect, render
from django.urls import reverse
from django.views.decorators.http import require_GET

from assessment.config import proposals, schema
from assessment.errors import ConfigIssue
from webapp.assessments import configform, sources, systems, workflow
from webapp.assessments.forms import JsonConfigForm
from webapp.assessments.models import Assessment, SystemModel
from webapp.assessments.views.lookups import editable_assessment, requested_site
from webapp.sites import access
from webapp.sites.models import Role, Site

RUNNING_NOT_EDITABLE = "A running assessment cannot be edited; cancel it or clone it."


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
        site = requested_site(request)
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
        messages.error(request, RUNNING_NOT_EDITABLE)
        return redirect("assessment", pk=a.pk)
    return _assessment_form(request, a)


@dataclass
class _Boxes:
    """The bound forms of the page: the config's boxes, the setpoint, the disturbances; the
    disturbances the boxes cannot edit (``kept``, e.g. csv series) stay as they are."""

    form: configform.ConfigForm
    setpoint: configform.SignalForm
    setpoint_editable: bool
    zset: object
    kept: list[dict]

    def filled(self) -> list:
        """The disturbance forms that hold a disturbance (not deleted, not blank)."""
        return [
            f
            for f in self.zset.forms
            if getattr(f, "cleaned_data", None)
            and not f.cleaned_data.get("DELETE")
            and not f.is_blank
        ]


def _variables(choice: systems.SystemChoice, full: dict) -> tuple[list[str], list[str]]:
    """The inputs and outputs a box may name: the model's, and those the config already names."""
    inputs, outputs = choice.inputs, choice.outputs
    for name in (configform.get_at(full, "/system/u"), configform.get_at(full, "/system/r")):
        if name and name not in inputs:
            inputs = inputs + [name]
    if configform.get_at(full, "/system/y") and full["system"]["y"] not in outputs:
        outputs = outputs + [full["system"]["y"]]
    return inputs, outputs


def _boxes(data, full: dict, choice: systems.SystemChoice) -> _Boxes:
    inputs, outputs = _variables(choice, full)
    setpoint_spec = configform.get_at(full, "/doe/setpoint") or {}
    disturbances = configform.get_at(full, "/doe/disturbances") or []
    editable_z = [d for d in disturbances if d.get("function") in configform.EDITABLE_FUNCTIONS]
    return _Boxes(
        form=configform.ConfigForm(
            data, outputs=outputs, inputs=inputs, initial=configform.ConfigForm.initial_from(full)
        ),
        setpoint=configform.SignalForm(
            data, prefix="sp", initial=configform.SignalForm.initial_for(setpoint_spec)
        ),
        setpoint_editable=setpoint_spec.get("function", "step") in configform.EDITABLE_FUNCTIONS,
        zset=configform.DisturbanceFormSet(
            data,
            prefix="z",
            initial=[configform.SignalForm.initial_for(d) for d in editable_z],
            form_kwargs={"variables": inputs},
        ),
        kept=[d for d in disturbances if d.get("function") not in configform.EDITABLE_FUNCTIONS],
    )


def _submitted_config(base: dict, boxes: _Boxes, rows: list) -> dict:
    """``base`` with what the boxes read as values written in (as the user config)."""
    config = copy.deepcopy(base)
    boxes.form.apply(config)
    if boxes.setpoint_editable:
        configform.set_at(config, "/doe/setpoint", boxes.setpoint.spec())
    for i, f in enumerate(rows):
        f.set_pointer(f"/doe/disturbances/{i}")
    configform.set_at(config, "/doe/disturbances", [f.spec() for f in rows] + boxes.kept)
    return config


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
    boxes = _boxes(request.POST if request.method == "POST" else None, full, choice)
    context.update(
        form=boxes.form,
        setpoint=boxes.setpoint,
        setpoint_editable=boxes.setpoint_editable,
        zset=boxes.zset,
        kept=boxes.kept,
        signal_parameters=json.dumps(configform.signal_parameters()),
        unplaced=[],
        far=proposals.far_ranges(full, systems.variables_of(choice)),
    )
    if request.method != "POST":
        return render(request, "assessments/form.html", context)
    return _submit(request, instance, site, choice, base, boxes, context)


def _submit(request, instance, site: Site, choice, base: dict, boxes: _Boxes, context: dict):
    """Check every box and the config they make; save it, or show the form with each problem."""
    forms_ok = [boxes.form.is_valid(), boxes.setpoint.is_valid(), boxes.zset.is_valid()]
    rows = boxes.filled()
    config = systems.user_config(_submitted_config(base, boxes, rows), choice)
    context["far"] = proposals.far_ranges(config, systems.variables_of(choice))
    issues = sources.validate(config, site_id=site.pk, system_model=choice.system_model)
    if issues or not all(forms_ok):
        placed = [boxes.form, boxes.setpoint, *rows]
        context["unplaced"] = configform.place_issues(issues, placed)
        context["error_summary"] = configform.error_summary(
            [boxes.form, boxes.setpoint, *boxes.zset.forms]
        )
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
        messages.error(request, RUNNING_NOT_EDITABLE)
        return redirect("assessment", pk=instance.pk)
    site = instance.site if instance is not None else requested_site(request)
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
    return JsonResponse(schema())
