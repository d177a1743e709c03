"""What an assessment can be run on: a bundled system type or a site's uploaded FMU.

Variable lists come from model descriptions (XML only; no binary is loaded here).
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field
from functools import lru_cache

from assessment.config import proposals
from models import fmu_path, list_models
from models.registry import list_system_types, system_type
from webapp.assessments.models import SystemModel

log = logging.getLogger("webapp.systems")


@dataclass(frozen=True)
class SystemChoice:
    """One entry of the system picker; ``key`` is "type:NAME" or "model:ID"."""

    key: str
    label: str
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    type_name: str | None = None
    library_model: str | None = None
    system_model: SystemModel | None = None
    description: str = ""


def describe_model(path):
    """The model description of the FMU at ``path`` (``assessment.fmi.fmu_description.describe_model``)."""
    # Imported when first used: the FMU layer (fmpy, assessment.fmi.fmu) adds about 270 ms to the
    # web process's start (measured after the URLs load); a page needs it only to read a model.
    from assessment.fmi.fmu_description import describe_model as describe

    return describe(path)


def system_types() -> list[dict]:
    """The bundled system types ({"name", "description", ...})."""
    out = []
    for item in list_system_types():
        out.append(item if isinstance(item, dict) else {"name": str(item)})
    return out


def preset(name: str) -> dict:
    """The config part a bundled system type fills in ({} when unknown)."""
    try:
        return system_type(name)
    except KeyError:
        return {}


def library_models() -> list[dict]:
    """The bundled models of the model library ({"name", "title", ...})."""
    return [m if isinstance(m, dict) else {"name": str(m)} for m in list_models()]


@lru_cache(maxsize=32)
def _library_variables(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    try:
        info = describe_model(fmu_path(name))
    except Exception:  # noqa: BLE001 - a model that cannot be built offers no lists
        log.warning("cannot read bundled model %s", name, exc_info=True)
        return (), ()
    return tuple(v.name for v in info.inputs), tuple(v.name for v in info.outputs)


@lru_cache(maxsize=32)
def _type_variables(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(inputs, outputs) of the FMU behind a system type, from its model description."""
    system = preset(name).get("system") or {}
    try:
        if system.get("fmu"):
            path = system["fmu"]
        elif system.get("model"):
            path = fmu_path(system["model"])
        else:
            return (), ()
        info = describe_model(path)
    except Exception:  # noqa: BLE001 - the picker then offers the preset's own names
        log.warning("cannot read the model of system type %s", name, exc_info=True)
        names = tuple(v for v in (system.get("u"), system.get("r")) if v)
        return names, tuple(v for v in (system.get("y"),) if v)
    return tuple(v.name for v in info.inputs), tuple(v.name for v in info.outputs)


def choices(site_models) -> list[SystemChoice]:
    """Every system type, then the site's uploaded models."""
    out = [
        SystemChoice(
            key=f"type:{t['name']}",
            label=f"{t['name']} (bundled)",
            type_name=t["name"],
            description=t.get("description", ""),
        )
        for t in system_types()
    ]
    out += [
        SystemChoice(
            key=f"lib:{m['name']}",
            label=f"{m.get('title') or m['name']} (model library)",
            library_model=m["name"],
            description=m.get("description", ""),
        )
        for m in library_models()
    ]
    out += [
        SystemChoice(
            key=f"model:{m.pk}",
            label=f"{m.name} ({f'model version {m.version}' if m.parent_id else 'uploaded FMU'})",
            system_model=m,
        )
        for m in site_models
    ]
    return out


def resolve(key: str, site_models) -> SystemChoice | None:
    """The choice for ``key`` with its variable lists, or None when it is not offered."""
    if key.startswith("type:"):
        name = key[5:]
        if name not in {t["name"] for t in system_types()}:
            return None
        inputs, outputs = _type_variables(name)
        return SystemChoice(
            key=key, label=name, inputs=list(inputs), outputs=list(outputs), type_name=name
        )
    if key.startswith("lib:"):
        name = key[4:]
        if name not in {m["name"] for m in library_models()}:
            return None
        inputs, outputs = _library_variables(name)
        return SystemChoice(
            key=key, label=name, inputs=list(inputs), outputs=list(outputs), library_model=name
        )
    if key.startswith("model:") and key[6:].isdigit():
        model = site_models.filter(pk=int(key[6:])).first()
        if model is None:
            return None
        return SystemChoice(
            key=key,
            label=model.name,
            inputs=list(model.model_info.get("inputs", [])),
            outputs=list(model.model_info.get("outputs", [])),
            system_model=model,
        )
    return None


def key_of(assessment) -> str:
    """The picker key of an existing assessment."""
    if assessment.system_model_id:
        return f"model:{assessment.system_model_id}"
    system = assessment.config.get("system")
    name = system if isinstance(system, str) else (system or {}).get("type")
    if name:
        return f"type:{name}"
    if isinstance(system, dict) and system.get("model"):
        return f"lib:{system['model']}"
    return ""


def starter_config(choice: SystemChoice) -> dict:
    """A user config to start the form from."""
    base = {
        "name": f"Assessment of {choice.label}",
        "controller": {"type": "pid", "kp": 1.0, "ti": 300.0},
    }
    if choice.type_name:
        base["system"] = choice.type_name
        return base
    type_name = type_of_model(choice.system_model)
    if type_name:
        return {**base, **typed_model_config(type_name)}
    outputs, inputs = choice.outputs, choice.inputs
    base["system"] = {"y": outputs[0] if outputs else "", "u": inputs[0] if inputs else ""}
    if choice.library_model:
        base["system"]["model"] = choice.library_model
    proposed = proposals.setpoint(variables_of(choice), base["system"]["y"])
    base["doe"] = {
        "n_scenarios": 10,
        "setpoint": proposed
        or {"function": "step", "initial": 0.0, "final": {"min": 1.0, "max": 2.0}},
    }
    return base


def type_of_model(model: SystemModel | None) -> str:
    """The bundled system type of a site's model or of the model it is a version of ("" for
    an FMU of the user's)."""
    seen = 0
    while model is not None and seen < 100:
        if model.system_type:
            return model.system_type
        model, seen = model.parent, seen + 1
    return ""


def typed_model_config(type_name: str) -> dict:
    """The bundled type's loop, operating boundaries (setpoint, disturbances, bounds) and
    times written out for a stored model of that type: the type's config without its FMU (the
    model's own is run, with the model version's parameter values under the type's)."""
    config = preset(type_name)
    system = dict(config.get("system") or {})
    system.pop("model", None)
    system.pop("fmu", None)
    return {**config, "system": system}


def user_config(config: dict, choice: SystemChoice) -> dict:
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


def variables_of(choice: SystemChoice) -> list[dict]:
    """The model description's variables behind a choice (dicts: name, causality, unit,
    start, description); empty when they cannot be read."""
    if choice.system_model is not None:
        return list(choice.system_model.model_info.get("variables") or [])
    if choice.library_model:
        return list(_library_description(choice.library_model))
    if choice.type_name:
        system = preset(choice.type_name).get("system") or {}
        if system.get("model"):
            return list(_library_description(system["model"]))
        if system.get("fmu"):
            return list(_file_description(str(system["fmu"])))
    return []


def units_of(assessment) -> dict[str, str]:
    """Variable name -> unit of the model behind an assessment (what the model says)."""
    site_models = SystemModel.objects.filter(pk=assessment.system_model_id)
    choice = resolve(key_of(assessment), site_models)
    if choice is None:
        return {}
    return {v["name"]: v["unit"] for v in variables_of(choice) if v.get("unit")}


@lru_cache(maxsize=32)
def _file_description(path: str) -> tuple[dict, ...]:
    try:
        return tuple(describe_model(path).to_dict().get("variables") or ())
    except Exception:  # noqa: BLE001 - a model that cannot be read tells no units
        log.warning("cannot read the model %s", path, exc_info=True)
        return ()


@lru_cache(maxsize=32)
def _library_description(name: str) -> tuple[dict, ...]:
    try:
        return tuple(describe_model(fmu_path(name)).to_dict().get("variables") or ())
    except Exception:  # noqa: BLE001 - a model that cannot be read proposes nothing
        log.warning("cannot read bundled model %s", name, exc_info=True)
        return ()


def y_unit(a, units: dict | None = None) -> str | None:
    """The unit of the assessment's y as its model names it (None when it names none)."""
    system = (a.resolved_config or a.config or {}).get("system")
    y = system.get("y") if isinstance(system, dict) else None
    return (units if units is not None else units_of(a)).get(y or "")
