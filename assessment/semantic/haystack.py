"""Loops from a Project Haystack export (Haystack 4 JSON or Zinc grids, read with phable), and
a site's loops written back as a Haystack 4 JSON grid.

``read`` takes the grid's entities by their markers: an equipment with ``ahu`` is an air
handling unit; an equipment whose ``equipRef`` leads to one is a part of it (its pump, its
valve); a ``point`` belongs to the unit its ``equipRef`` leads to. A point's tags are its
markers with those of the part it is a point of (a ``speed cmd`` of a ``pump`` equipment is a
``pump speed cmd``); ``roles.find_loops`` does the rest.
"""

from __future__ import annotations

import json
import re

from phable.io.ph_json import ph_from_json, ph_to_json
from phable.io.ph_zinc import ph_from_zinc
from phable.kinds import Grid, Marker, Number, Ref, Uri

from assessment.errors import LoopcheckError
from assessment.measured.units import UnitError, canonical
from assessment.semantic import roles

#: Haystack units and Loopcheck's names of them (others through ``units.canonical``).
UNITS = {"°C": "degC", "°F": "degF", "K": "K", "%": "%", "m³/h": "m3/h"}
FORMATS = ("json", "zinc")
#: The tags of an export's loop rows (Haystack tag names are camelCase).
ROLE_TAGS = {"y": "loopcheckYRef", "u": "loopcheckURef", "r": "loopcheckRRef"}
_TAG = re.compile(r"[a-z][A-Za-z0-9_]*")


class HaystackError(LoopcheckError):
    code = "haystack_invalid"


def parse(text: str, fmt: str) -> Grid:
    """The grid of a Haystack 4 JSON or Zinc text."""
    if fmt not in FORMATS:
        raise HaystackError(f"format must be json or zinc, got {fmt!r}")
    try:
        grid = ph_from_json(json.loads(text)) if fmt == "json" else ph_from_zinc(text)
    except json.JSONDecodeError as exc:
        raise HaystackError(f"the Haystack export is not JSON: {exc}") from None
    except (ValueError, KeyError, TypeError, IndexError, AttributeError, AssertionError) as exc:
        # phable's decoders raise what their input makes them hit (its Zinc reader asserts).
        raise HaystackError(f"the Haystack export is not a {fmt} grid: {exc!r}") from None
    if not isinstance(grid, Grid):
        raise HaystackError("the Haystack export is not a grid")
    return grid


def _id(value) -> str:
    return value.val if isinstance(value, Ref) else ""


def _markers(row: dict) -> frozenset[str]:
    return frozenset(k for k, v in row.items() if isinstance(v, Marker))


def _name(row: dict) -> str:
    for key in ("dis", "navName"):
        if isinstance(row.get(key), str) and row[key].strip():
            return row[key].strip()
    ref = row.get("id")
    return (ref.dis if isinstance(ref, Ref) and ref.dis else "") or _id(ref)


def _unit(row: dict) -> str:
    unit = row.get("unit")
    if not isinstance(unit, str) and isinstance(row.get("curVal"), Number):
        unit = row["curVal"].unit
    if not unit:
        return ""
    try:
        return UNITS.get(unit) or canonical(unit) or ""
    except UnitError:
        return str(unit)


def _point(row: dict, equip: dict | None) -> roles.Point:
    own = _markers(row)
    tags = set(own)
    if equip is not None and "ahu" not in _markers(equip):
        tags |= _markers(equip) - roles.GENERIC_TAGS
    return roles.Point(
        id=_id(row.get("id")),
        name=_name(row),
        tags=frozenset(tags),
        unit=_unit(row),
        kind=" ".join(sorted(own)),
        equip=_id(row.get("equipRef")),
    )


def _unit_of(equip_id: str, equips: dict) -> str | None:
    """The id of the air handling unit that ``equip_id`` is or is a part of, or None."""
    seen = set()
    while equip_id and equip_id not in seen:
        seen.add(equip_id)
        row = equips.get(equip_id)
        if row is None:
            return None
        if "ahu" in _markers(row):
            return equip_id
        equip_id = _id(row.get("equipRef"))
    return None


def read(text: str, fmt: str = "json") -> dict:
    """The loops of a Haystack export (``roles.find_loops``' answer, ``source`` "haystack")."""
    rows = [r for r in parse(text, fmt).rows if isinstance(r, dict)]
    equips = {_id(r.get("id")): r for r in rows if "equip" in _markers(r) and _id(r.get("id"))}
    units = {
        i: roles.Unit(id=i, name=_name(r))
        for i, r in sorted(equips.items())
        if "ahu" in _markers(r)
    }
    loose = []
    for row in rows:
        if "point" not in _markers(row):
            continue
        equip = equips.get(_id(row.get("equipRef")))
        point = _point(row, equip)
        unit = _unit_of(point.equip, equips)
        if not point.id:
            reason = "a point without an id: a BMS could not map it back"
        elif unit is None:
            reason = (
                "it has no equipRef"
                if not point.equip
                else f"its equipRef @{point.equip} leads to no ahu equipment"
            )
        else:
            units[unit].points.append(point)
            if point.equip != unit:
                units[unit].parts[point.equip] = _name(equip)
            continue
        loose.append({**roles._point_dict(point), "reason": reason})
    return roles.find_loops(list(units.values()), loose, source="haystack")


# --------------------------------------------------------------------------- export


def _markers_of(text: str) -> dict:
    return {m: Marker() for m in text.split() if _TAG.fullmatch(m)}


def _point_row(loop: dict, role: str) -> dict:
    haystack = roles.known_point(loop, "haystack", role)
    brick = roles.known_point(loop, "brick", role)
    rule = roles.rule_of(loop, role)
    pid = haystack["id"] if haystack else f"loopcheck.{loop['id']}.{role.replace(':', '.')}"
    about = roles.described(loop, role)
    row = {"id": Ref(pid, about["name"] or None), "point": Marker()}
    markers = haystack["kind"] if haystack else " ".join(rule.haystack if rule else ())
    row.update(_markers_of(markers))
    if about["name"]:
        row["dis"] = about["name"]
    if about["unit"]:
        row["unit"] = next((k for k, v in UNITS.items() if v == about["unit"]), about["unit"])
    if haystack and haystack.get("equip"):
        row["equipRef"] = Ref(haystack["equip"])
    if brick:
        row["brickUri"] = Uri(brick["id"])
    return row


def _loop_row(loop: dict, refs: dict[str, str]) -> dict:
    haystack, brick = loop.get("haystack") or {}, loop.get("brick") or {}
    row = {
        "id": Ref(f"loopcheck.loop.{loop['id']}", loop["name"]),
        "dis": loop["name"],
        "loopcheckLoop": Marker(),
        "loopcheckId": Number(float(loop["id"])),
    }
    if loop.get("system_type"):
        row["loopcheckSystemType"] = loop["system_type"]
    if haystack.get("id"):
        row["loopcheckEntityRef"] = Ref(haystack["id"])
    equipment = haystack.get("equipment")
    if equipment:
        row["equipRef"] = Ref(equipment["id"], equipment.get("name") or None)
    if brick.get("id"):
        row["brickUri"] = Uri(brick["id"])
    for role, pid in refs.items():
        if role in ROLE_TAGS:
            row[ROLE_TAGS[role]] = Ref(pid)
    disturbances = [Ref(pid) for role, pid in refs.items() if role.startswith("d:")]
    if disturbances:
        row["loopcheckDisturbanceRefs"] = disturbances
    row.update(_result_tags(loop.get("result") or {}))
    return row


def _result_tags(result: dict) -> dict:
    """The tags of a loop's latest results: status, eta, the assessment and its suggestion."""
    row: dict = {}
    if result.get("status"):
        row["loopcheckStatus"] = result["status"]
    for key, tag in (("eta_mean", "loopcheckEtaMean"), ("eta_worst", "loopcheckEtaWorst")):
        if result.get(key) is not None:
            row[tag] = Number(float(result[key]))
    if result.get("assessment") is not None:
        row["loopcheckAssessment"] = Number(float(result["assessment"]))
    suggestion = result.get("suggestion") or {}
    for key, unit in (("kp", "%/K"), ("ti", "s"), ("td", "s")):
        if suggestion.get(key) is not None:
            row[f"loopcheckSuggested{key.capitalize()}"] = Number(float(suggestion[key]), unit)
    if suggestion:
        row["loopcheckRecommended"] = bool(suggestion.get("recommended"))
    return row


def write(loops: list[dict]) -> str:
    """A Haystack 4 JSON grid of ``loops`` (the dicts of ``brick.write``): the points of each
    loop (their own ids and markers when they came from a Haystack export, else ids in the
    ``loopcheck.`` space with the markers of their role and ``brickUri``), and a row per loop
    with the ``loopcheckLoop`` marker, refs to its points and its latest results."""
    rows: list[dict] = []
    seen: set[str] = set()

    def add(row: dict) -> None:
        if row["id"].val not in seen:
            seen.add(row["id"].val)
            rows.append(row)

    for loop in loops:
        unit = (loop.get("haystack") or {}).get("equipment")
        if unit:
            add({"id": Ref(unit["id"]), "dis": unit["name"], "equip": Marker(), "ahu": Marker()})
        part = (loop.get("haystack") or {}).get("actuator")
        if part and unit:
            add(
                {
                    "id": Ref(part["id"]),
                    "dis": part["name"],
                    "equip": Marker(),
                    "equipRef": Ref(unit["id"]),
                }
            )
        refs = {}
        for role in roles.export_roles(loop):
            row = _point_row(loop, role)
            refs[role] = row["id"].val
            add(row)
        rows.append(_loop_row(loop, refs))
    grid = Grid.to_grid(rows, {"ver": "3.0", "loopcheckExport": Marker()})
    return ph_to_json(grid)
