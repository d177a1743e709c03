"""A site's loops imported from its Brick model or Haystack export (``assessment.semantic``).

Each loop the model gives is matched to a loop of the site by its Brick entity or Haystack id,
else by its name; a match gets the model's ids and point names, anything else is created as a
loop of the bundled system type of its kind. The controller's parameters are not in such a
model: a new loop takes ``kp``, ``ti``, ``td`` and ``action`` from the request, else those of
its kind (``DEFAULT_CONTROLLERS``), and the report says so.
"""

from __future__ import annotations

from django.db import transaction

from assessment.errors import LoopcheckError
from assessment.semantic import brick, haystack
from webapp.loops import records
from webapp.loops.models import Loop

#: format -> (source, reader)
FORMATS = {
    "brick": ("brick", brick.read),
    "haystack-json": ("haystack", lambda text: haystack.read(text, "json")),
    "haystack-zinc": ("haystack", lambda text: haystack.read(text, "zinc")),
}
EXTENSIONS = {".ttl": "brick", ".json": "haystack-json", ".zinc": "haystack-zinc"}
#: The internal PI of each kind's bundled model (models/registry.py), until the BMS's are known.
DEFAULT_CONTROLLERS = {
    "reheater-pump": {"kp": 11.25, "ti": 300.0, "td": 0.0, "action": "direct"},
    "reheater-valve": {"kp": 1.0, "ti": 180.0, "td": 0.0, "action": "direct"},
}
#: Largest model file read (bytes).
MAX_BYTES = 10 * 1024 * 1024
CONTROLLER_KEYS = ("kp", "ti", "td", "action")


class ImportError_(LoopcheckError):  # noqa: N801 - not the builtin
    code = "semantic_import"


def format_of(name: str, given: str = "") -> str:
    """The format asked for, else the one of the file name's extension."""
    if given:
        if given not in FORMATS:
            raise ImportError_(f"format must be one of {', '.join(FORMATS)}, got {given!r}")
        return given
    for ext, fmt in EXTENSIONS.items():
        if name.lower().endswith(ext):
            return fmt
    raise ImportError_(
        f"give the format ({', '.join(FORMATS)}): the file name {name!r} does not say it"
    )


def _match(site, source: str, found: dict) -> Loop | None:
    field = "brick_uri" if source == "brick" else "haystack_id"
    loop = Loop.objects.filter(site=site, **{field: found["id"]}).first()
    return loop or Loop.objects.filter(site=site, name=found["name"]).first()


def _raw(found: dict, controller: dict) -> dict:
    points = found["points"]
    raw = {"name": found["name"], "equipment": found["equipment"]["name"][:200]}
    raw["system"] = found["system_type"]
    for role in ("y", "u", "r"):
        if role in points:
            raw[f"{role}_point"] = points[role]["name"]
            raw[f"{role}_unit"] = points[role]["unit"]
    return {**raw, **controller}


def _disturbances(found: dict) -> list[dict]:
    return [
        {"name": p["name"], "unit": p["unit"], "variable": role[2:]}
        for role, p in sorted(found["points"].items())
        if role.startswith("d:")
    ]


def _identify(loop: Loop, source: str, found: dict) -> None:
    """Give ``loop`` the model's ids and its point names and units."""
    part = {k: found[k] for k in ("id", "kind", "equipment", "actuator", "points")}
    loop.semantic = {**(loop.semantic or {}), source: part}
    if source == "brick":
        loop.brick_uri = found["id"]
    else:
        loop.haystack_id = found["id"]
    points = dict(loop.points or {})
    for role in ("y", "u", "r"):
        if role in found["points"]:
            p = found["points"][role]
            points[role] = {"name": p["name"], "unit": p["unit"]}
    if _disturbances(found):
        points["disturbances"] = _disturbances(found)
    loop.points = points
    loop.save(update_fields=["semantic", "brick_uri", "haystack_id", "points"])


def _one(site, user, source: str, found: dict, controller: dict) -> dict:
    loop = _match(site, source, found)
    other = (loop.brick_uri if source == "brick" else loop.haystack_id) if loop else ""
    if loop is not None and other and other != found["id"]:
        return {
            "id": found["id"],
            "name": found["name"],
            "reason": f"a loop named {found['name']!r} of another {source} entity ({other}) "
            "exists at this site",
        }
    created = loop is None
    if created:
        given = {k: v for k, v in controller.items() if v not in (None, "")}
        fields = records.clean(_raw(found, {**DEFAULT_CONTROLLERS[found["kind"]], **given}), site)
        loop = Loop.objects.create(site=site, created_by=user, **fields)
    _identify(loop, source, found)
    return {
        "loop": loop.pk,
        "name": loop.name,
        "created": created,
        "id": found["id"],
        "system_type": found["system_type"],
        "points": {role: {"id": p["id"], "name": p["name"]} for role, p in found["points"].items()},
    }


def import_model(site, user, text: str, fmt: str, *, controller: dict | None = None) -> dict:
    """Read a model and create or update the site's loops: {"source", "format", "loops":
    [{"loop", "name", "created", "id", "system_type", "points": {role: {"id", "name"}}}],
    "unplaced": [{"id", "name", "reason", ...}], "controller"}. ImportError_ or
    RecordError (a controller field given that is not valid) for bad input."""
    source, read = FORMATS[fmt]
    found = read(text)
    controller = {k: (controller or {}).get(k) for k in CONTROLLER_KEYS}
    loops, unplaced = [], list(found["unplaced"])
    with transaction.atomic():
        for item in found["loops"]:
            answer = _one(site, user, source, item, controller)
            (loops if "loop" in answer else unplaced).append(answer)
    note = (
        "the model does not hold controller parameters: new loops took "
        + ("the ones given" if any(controller.values()) else "their kind's bundled defaults")
        + "; record the BMS's values on each loop"
    )
    return {
        "source": source,
        "format": fmt,
        "loops": loops,
        "unplaced": unplaced,
        "controller": note,
    }
