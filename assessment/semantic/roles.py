"""The roles of a loop's points, one table for every semantic model (Brick, Project Haystack).

A reader (``brick``, ``haystack``) turns a building's model into ``Unit`` s: an air handling
unit with every point of it and of its parts (the reheater's coil, pump and valve), each point
with Haystack-style tags (``discharge air temp sensor``; a Brick class is turned into the same
tags). ``find_loops`` maps the points of each unit to the loops of ``LOOP_KINDS`` by the tags
of their roles (y, u, r, the disturbances) and says what it could not place, by id.

Each loop kind names the bundled system type it is assessed on and, per role, the Brick class
and the Haystack markers that an export states for a point that came from the other model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: Tags that say what an entity is, not what it measures: never needed, never in the way.
GENERIC_TAGS = frozenset({"point", "equip", "his", "cur", "writable", "site", "ahu"})


@dataclass(frozen=True)
class Point:
    """A point of a building's model: ``id`` (a Brick entity's URI, a Haystack id), the name
    the BMS shows, its tags, its unit (Loopcheck's text: degC, %, K; "" when unknown), what the
    model calls it (``kind``: a Brick class or the Haystack markers) and the id of the
    equipment it is a point of (``equip``)."""

    id: str
    name: str
    tags: frozenset[str]
    unit: str = ""
    kind: str = ""
    equip: str = ""


@dataclass
class Unit:
    """An air handling unit: its id and name, and the points of it and of its parts with the
    name of each part (``parts``: equipment id -> name)."""

    id: str
    name: str
    points: list[Point] = field(default_factory=list)
    parts: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Rule:
    """One role of a loop kind: the tags its point must have (``all``), at least one of
    ``any`` (when given; the first of them preferred), none of ``none``; ``brick`` and ``haystack`` are what an export
    states for the point when the model it came from said nothing of the other."""

    role: str
    all: frozenset[str]
    any: tuple[str, ...] = ()
    none: frozenset[str] = frozenset()
    required: bool = True
    label: str = ""
    brick: str = ""
    haystack: tuple[str, ...] = ()

    def fits(self, point: Point) -> bool:
        tags = point.tags
        return (
            self.all <= tags
            and (not self.any or any(t in tags for t in self.any))
            and not (self.none & tags)
        )


@dataclass(frozen=True)
class LoopKind:
    key: str
    label: str
    system_type: str
    rules: tuple[Rule, ...]

    def rule(self, role: str) -> Rule:
        return next(r for r in self.rules if r.role == role)


def _tags(text: str) -> frozenset[str]:
    return frozenset(text.split())


#: Disturbance roles are named "d:" + the FMU input they drive.
LOOP_KINDS: tuple[LoopKind, ...] = (
    LoopKind(
        key="reheater-pump",
        label="reheater pump loop",
        system_type="reheater-pump-loop",
        rules=(
            Rule(
                "y",
                _tags("discharge air temp sensor"),
                label="the discharge (supply) air temperature sensor",
                brick="Supply_Air_Temperature_Sensor",
                haystack=("discharge", "air", "temp", "sensor", "point"),
            ),
            Rule(
                "u",
                _tags("pump cmd"),
                none=_tags("enable run"),
                label="the hot-water pump's speed command",
                brick="Speed_Command",
                haystack=("pump", "speed", "cmd", "point"),
            ),
            Rule(
                "r",
                _tags("discharge air temp sp"),
                required=False,
                label="the discharge air temperature setpoint",
                brick="Supply_Air_Temperature_Setpoint",
                haystack=("discharge", "air", "temp", "sp", "point"),
            ),
            Rule(
                "d:T_air_in",
                _tags("air temp sensor"),
                any=("entering", "mixed", "outside"),
                required=False,
                label="the air temperature entering the coil",
                brick="Mixed_Air_Temperature_Sensor",
                haystack=("mixed", "air", "temp", "sensor", "point"),
            ),
        ),
    ),
    LoopKind(
        key="reheater-valve",
        label="reheater valve loop",
        system_type="reheater-valve-loop",
        rules=(
            Rule(
                "y",
                _tags("hot water leaving temp sensor"),
                label="the hot water temperature leaving the valve to the coil",
                brick="Leaving_Hot_Water_Temperature_Sensor",
                haystack=("hot", "water", "leaving", "temp", "sensor", "point"),
            ),
            Rule(
                "u",
                _tags("valve cmd"),
                none=_tags("enable run"),
                label="the hot-water valve's position command",
                brick="Valve_Position_Command",
                haystack=("hot", "water", "valve", "cmd", "point"),
            ),
            Rule(
                "r",
                _tags("hot water leaving temp sp"),
                required=False,
                label="the leaving hot water temperature setpoint",
                brick="Leaving_Hot_Water_Temperature_Setpoint",
                haystack=("hot", "water", "leaving", "temp", "sp", "point"),
            ),
            Rule(
                "d:T_supply",
                _tags("hot water entering temp sensor"),
                required=False,
                label="the hot water temperature entering from the plant",
                brick="Entering_Hot_Water_Temperature_Sensor",
                haystack=("hot", "water", "entering", "temp", "sensor", "point"),
            ),
        ),
    ),
)

KINDS = {k.key: k for k in LOOP_KINDS}


def _point_dict(p: Point) -> dict:
    return {"id": p.id, "name": p.name, "unit": p.unit, "kind": p.kind, "equip": p.equip}


def _candidates(rule: Rule, pool: list[Point]) -> list[Point]:
    """The points of ``pool`` that fit ``rule``, the closest first: by the preference of
    ``rule.any``, then the fewest other tags."""

    def rank(p: Point):
        preferred = next((k for k, t in enumerate(rule.any) if t in p.tags), 0)
        return (preferred, len(p.tags - rule.all - GENERIC_TAGS), p.id)

    return sorted((p for p in pool if rule.fits(p)), key=rank)


def _loop_of(unit: Unit, kind: LoopKind, pool: list[Point], unplaced: list[dict]):
    """The loop of ``kind`` in ``unit`` (its points taken out of ``pool``), or None when a
    required role has no point (the points it found go back to the pool)."""
    chosen: dict[str, Point] = {}
    for rule in kind.rules:
        found = _candidates(rule, [p for p in pool if p not in chosen.values()])
        if found:
            chosen[rule.role] = found[0]
            for other in found[1:]:
                unplaced.append(
                    {
                        **_point_dict(other),
                        "reason": f"a second point for {rule.label} of {unit.name}'s "
                        f"{kind.label}; {found[0].id} was taken",
                    }
                )
                pool.remove(other)
    missing = [r for r in kind.rules if r.required and r.role not in chosen]
    if missing:
        if chosen:
            lacking = " and ".join(r.label for r in missing)
            for p in chosen.values():
                unplaced.append(
                    {
                        **_point_dict(p),
                        "reason": f"would be part of {unit.name}'s {kind.label}, which lacks "
                        f"{lacking}",
                    }
                )
                pool.remove(p)
        return None
    for p in chosen.values():
        pool.remove(p)
    actuator = chosen["u"]
    # The loop is named by its actuator: the pump or valve when the model has it as equipment
    # of its own, else the command point itself.
    own_part = actuator.equip if actuator.equip and actuator.equip != unit.id else ""
    return {
        "id": own_part or actuator.id,
        "kind": kind.key,
        "name": f"{unit.name} {kind.label}",
        "system_type": kind.system_type,
        "equipment": {"id": unit.id, "name": unit.name},
        "actuator": {"id": own_part, "name": unit.parts.get(own_part, "")} if own_part else None,
        "points": {role: _point_dict(p) for role, p in chosen.items()},
    }


def find_loops(units: list[Unit], loose: list[dict], *, source: str) -> dict:
    """The loops of ``units`` by ``LOOP_KINDS``: {"source", "loops": [...], "unplaced":
    [{"id", "name", "unit", "kind", "equip", "reason"}]}; ``loose`` are the entities the reader
    could not put into a unit (already with their reason)."""
    loops, unplaced = [], list(loose)
    for unit in units:
        pool = list(unit.points)
        for kind in LOOP_KINDS:
            loop = _loop_of(unit, kind, pool, unplaced)
            if loop is not None:
                loops.append(loop)
        for p in pool:
            tags = " ".join(sorted(p.tags - GENERIC_TAGS)) or "none"
            unplaced.append(
                {**_point_dict(p), "reason": f"no role of a loop fits its tags ({tags})"}
            )
    unplaced.sort(key=lambda u: u["id"])
    return {"source": source, "loops": loops, "unplaced": unplaced}


# --------------------------------------------------------------------------- for the writers


def known_point(loop: dict, source: str, role: str) -> dict | None:
    """What the ``source`` model ("brick", "haystack") said of the point of ``role`` of an
    export's ``loop`` dict (see ``brick.write``), or None."""
    return (((loop.get(source) or {}).get("points")) or {}).get(role)


def export_roles(loop: dict) -> list[str]:
    """The roles an export states for ``loop``: those of its record and of either model."""
    found = set(loop.get("points") or {})
    for source in ("brick", "haystack"):
        found |= set(((loop.get(source) or {}).get("points")) or {})
    return sorted(found)


def described(loop: dict, role: str) -> dict:
    """The name and unit of a role's point: the record's, else a model's."""
    for point in (
        (loop.get("points") or {}).get(role),
        known_point(loop, "brick", role),
        known_point(loop, "haystack", role),
    ):
        if point and point.get("name"):
            return {"name": point["name"], "unit": point.get("unit") or ""}
    return {"name": "", "unit": ""}


def rule_of(loop: dict, role: str) -> Rule | None:
    kind = KINDS.get(loop.get("kind") or "")
    return next((r for r in kind.rules if r.role == role), None) if kind else None
