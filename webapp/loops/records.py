"""The rules of a loop record, one place for the pages, the API and the point-list CSV.

``clean(raw, site)`` takes the flat fields (as a form, a JSON body or a CSV row gives them)
and returns the model's fields, or the errors by field name. The point list is a CSV with a
header row and one loop a row (``POINT_LIST_COLUMNS``); ``import_point_list`` creates every
row that is valid and reports each other one by its line and field.
"""

from __future__ import annotations

import csv
import io
import math
import re

from django.db import transaction

from assessment.advice.analysis import vendor_terms
from models.registry import SYSTEM_TYPES
from webapp.assessments.models import SystemModel
from webapp.loops.models import Action, Loop

#: The columns of a point list, in order; only ``name`` and ``y_point`` are required.
POINT_LIST_COLUMNS = (
    "name",
    "equipment",
    "system",
    "system_model",
    "controller",
    "kp",
    "ti",
    "td",
    "action",
    "u_min",
    "u_max",
    "y_point",
    "y_unit",
    "u_point",
    "u_unit",
    "r_point",
    "r_unit",
    "disturbances",
    "tags",
    "band",
    "every_days",
)
_DISTURBANCE = re.compile(r"^\s*([^\[\]]+?)\s*(?:\[\s*([^\[\]]*?)\s*\])?\s*$")


class RecordError(ValueError):
    """A loop's fields that are not valid: ``errors`` maps a field to its message."""

    def __init__(self, errors: dict[str, str]):
        self.errors = errors
        super().__init__("; ".join(f"{k}: {v}" for k, v in errors.items()))


def _text(raw: dict, key: str) -> str:
    value = raw.get(key)
    return "" if value is None else str(value).strip()


def _number(raw: dict, key: str, errors: dict, *, default=None, positive=False, allow_none=True):
    text = _text(raw, key)
    if text == "" or text.lower() == "none":
        if default is None and not allow_none:
            errors[key] = "is required"
        return default
    try:
        value = float(text.replace(",", ".") if text.count(",") == 1 and "." not in text else text)
    except ValueError:
        errors[key] = f"must be a number, got {text!r}"
        return None
    if not math.isfinite(value) or (positive and value <= 0) or (not positive and value < 0):
        errors[key] = f"must be a number {'>' if positive else '>='} 0, got {text!r}"
        return None
    return value


def _split(text: str) -> list[str]:
    return [p.strip() for p in re.split(r"[;|]", text) if p.strip()]


def disturbances_of(text) -> list[dict]:
    """'T_out [degC]; solar [W/m2]' -> [{"name", "unit"}]; a list of dicts passes through."""
    if isinstance(text, list):
        return [{"name": str(d.get("name", "")).strip(), "unit": d.get("unit") or ""} for d in text]
    out = []
    for part in _split(str(text or "")):
        m = _DISTURBANCE.match(part)
        out.append({"name": m.group(1), "unit": m.group(2) or ""} if m else {"name": part})
    return out


def _controller(raw: dict, errors: dict) -> dict:
    kind = _text(raw, "controller") or "pid"
    if kind not in ("pid", "pi", "p"):
        errors["controller"] = f"must be pid, pi or p, got {kind!r}"
    kp = _number(raw, "kp", errors, positive=True, allow_none=False)
    ti = None if kind == "p" else _number(raw, "ti", errors, positive=True)
    td = 0.0 if kind in ("p", "pi") else _number(raw, "td", errors, default=0.0)
    action = _text(raw, "action") or Action.DIRECT
    if action not in Action.values:
        errors["action"] = f"must be direct or reverse, got {action!r}"
    u_min = _number(raw, "u_min", errors, default=0.0)
    u_max = _number(raw, "u_max", errors, default=100.0)
    if u_min is not None and u_max is not None and not u_max > u_min:
        errors["u_max"] = f"must be > u_min ({u_min:g}), got {u_max:g}"
    return {
        "type": "pid",
        "form": kind,
        "kp": kp,
        "ti": ti,
        "td": td,
        "action": action,
        "u_min": u_min,
        "u_max": u_max,
    }


def _system(raw: dict, site, errors: dict) -> tuple[str, SystemModel | None]:
    system_type = _text(raw, "system")
    model_ref = _text(raw, "system_model")
    model = None
    if model_ref:
        try:
            model = SystemModel.objects.get(site=site, pk=int(model_ref))
        except (ValueError, SystemModel.DoesNotExist):
            errors["system_model"] = f"no system model {model_ref!r} at this site"
    if system_type and system_type not in SYSTEM_TYPES:
        names = ", ".join(sorted(SYSTEM_TYPES))
        errors["system"] = f"unknown system type {system_type!r} (one of {names})"
    if system_type and model_ref:
        errors["system"] = "give a bundled system type or a system model, not both"
    return system_type, model


def clean(raw: dict, site, *, instance: Loop | None = None) -> dict:
    """The model fields of a loop from flat fields (see POINT_LIST_COLUMNS); RecordError."""
    errors: dict[str, str] = {}
    name = _text(raw, "name")
    if not name:
        errors["name"] = "is required"
    elif len(name) > 200:
        errors["name"] = "is longer than 200 characters"
    else:
        same = Loop.objects.filter(site=site, name=name)
        if instance is not None:
            same = same.exclude(pk=instance.pk)
        if same.exists():
            errors["name"] = f"a loop named {name!r} exists at this site"
    system_type, model = _system(raw, site, errors)
    controller = _controller(raw, errors)
    points = {}
    for key in ("y", "u", "r"):
        point = _text(raw, f"{key}_point")
        points[key] = {"name": point, "unit": _text(raw, f"{key}_unit")}
    if not points["y"]["name"]:
        errors["y_point"] = "is required (the BMS name of the controlled variable)"
    points["disturbances"] = disturbances_of(raw.get("disturbances"))
    tags = raw.get("tags")
    tags = [str(t).strip() for t in tags if str(t).strip()] if isinstance(tags, list) else None
    band = _number(raw, "band", errors, default=0.5, positive=True)
    every = _number(raw, "every_days", errors, positive=True)
    if errors:
        raise RecordError(errors)
    return {
        "name": name,
        "equipment": _text(raw, "equipment")[:200],
        "system_type": system_type,
        "system_model": model,
        "controller": controller,
        "points": points,
        "tags": tags if tags is not None else _split(_text(raw, "tags")),
        "band": band,
        "every_days": None if every is None else int(every),
    }


def flat(loop: Loop) -> dict:
    """A loop's fields as ``clean`` takes them (the form's initial values, a CSV row)."""
    c, p = loop.controller, loop.points
    return {
        "name": loop.name,
        "equipment": loop.equipment,
        "system": loop.system_type,
        "system_model": loop.system_model_id or "",
        "controller": c.get("form", "pid"),
        "kp": c.get("kp"),
        "ti": "" if c.get("ti") is None else c.get("ti"),
        "td": c.get("td", 0.0),
        "action": c.get("action", Action.DIRECT),
        "u_min": c.get("u_min", 0.0),
        "u_max": c.get("u_max", 100.0),
        **{f"{k}_point": (p.get(k) or {}).get("name", "") for k in ("y", "u", "r")},
        **{f"{k}_unit": (p.get(k) or {}).get("unit", "") for k in ("y", "u", "r")},
        "disturbances": "; ".join(
            f"{d['name']} [{d['unit']}]" if d.get("unit") else d["name"]
            for d in p.get("disturbances", [])
        ),
        "tags": "; ".join(loop.tags),
        "band": loop.band,
        "every_days": loop.every_days or "",
    }


def vendor(controller: dict) -> dict | None:
    """The controller in vendors' terms (Xp, Tn, Tv; ``analysis.vendor_terms``)."""
    kp = controller.get("kp")
    if not kp:
        return None
    span = float(controller.get("u_max", 100.0)) - float(controller.get("u_min", 0.0))
    return vendor_terms(
        float(kp), controller.get("ti"), float(controller.get("td") or 0.0), u_range=span
    )


def create(raw: dict, site, user) -> Loop:
    """A new loop of ``site`` from flat fields; RecordError."""
    return Loop.objects.create(site=site, created_by=user, **clean(raw, site))


def update(loop: Loop, raw: dict) -> Loop:
    """Change ``loop``'s fields (not its controller: that is a recorded change); RecordError."""
    fields = clean({**flat(loop), **raw, "kp": loop.controller.get("kp")}, loop.site, instance=loop)
    fields.pop("controller")
    for key, value in fields.items():
        setattr(loop, key, value)
    loop.save()
    return loop


def import_point_list(text: str, site, user) -> tuple[list[Loop], list[dict]]:
    """Create a loop for every valid row of a point-list CSV; the others as {"line", "name",
    "errors": {field: message}}. A header that lacks ``name`` or names unknown columns is one
    error of line 1. Names repeated within the file are refused at their second row."""
    sample = text[:4096]
    try:
        dialect = csv.Sniffer().sniff(sample, delimiters=",;\t")
    except csv.Error:
        dialect = csv.excel
    reader = csv.DictReader(io.StringIO(text), dialect=dialect)
    header = [h.strip() for h in (reader.fieldnames or [])]
    unknown = [h for h in header if h and h not in POINT_LIST_COLUMNS]
    if "name" not in header or unknown:
        why = f"unknown columns {', '.join(unknown)}" if unknown else "no column 'name'"
        columns = ", ".join(POINT_LIST_COLUMNS)
        return [], [{"line": 1, "name": "", "errors": {"header": f"{why} (columns: {columns})"}}]
    created, failed = [], []
    for row in reader:
        raw = {k.strip(): v for k, v in row.items() if k}
        line = reader.line_num
        if not any((v or "").strip() for v in raw.values()):
            continue
        try:
            with transaction.atomic():
                created.append(create(raw, site, user))
        except RecordError as exc:
            failed.append({"line": line, "name": _text(raw, "name"), "errors": exc.errors})
    return created, failed
