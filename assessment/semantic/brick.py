"""Loops from a Brick model (Turtle, read with rdflib), and a site's loops written back as Brick.

``read`` finds the air handling units by SPARQL over the Brick classes (a class the model
declares as a subclass of a known one counts as that one), their parts and the equipment that
feeds them (``brick:hasPart``/``brick:isPartOf``, ``brick:feeds``/``brick:isFedBy``), and the
points of each (``brick:hasPoint``/``brick:isPointOf``). A point's tags are those of its class
(``CLASS_TAGS``) with those of the equipment it is a point of (``EQUIPMENT_TAGS``: a speed
command of a hot-water pump is a ``pump speed cmd``); ``roles.find_loops`` does the rest.

``write`` states a site's loops with their points and latest results as Turtle: the points and
equipment in Brick, each loop and its results in the small Loopcheck vocabulary (``LC``),
whose SHACL shapes ``shapes`` checks.
"""

from __future__ import annotations

from collections import defaultdict

from rdflib import RDF, RDFS, XSD, BNode, Graph, Literal, Namespace, URIRef

from assessment.errors import LoopcheckError
from assessment.semantic import roles

BRICK = Namespace("https://brickschema.org/schema/Brick#")
UNIT = Namespace("http://qudt.org/vocab/unit/")
#: The Loopcheck vocabulary of an export: loops, their roles and their results.
LC = Namespace("urn:loopcheck:vocabulary#")

AHU_CLASSES = ("AHU", "Air_Handling_Unit", "RTU", "Rooftop_Unit", "DOAS", "Makeup_Air_Unit")

#: Brick point classes and their tags (Brick names supply air what Haystack calls discharge).
CLASS_TAGS = {
    "Supply_Air_Temperature_Sensor": "discharge supply air temp sensor",
    "Discharge_Air_Temperature_Sensor": "discharge supply air temp sensor",
    "Supply_Air_Temperature_Setpoint": "discharge supply air temp sp",
    "Discharge_Air_Temperature_Setpoint": "discharge supply air temp sp",
    "Mixed_Air_Temperature_Sensor": "mixed air temp sensor",
    "Outside_Air_Temperature_Sensor": "outside air temp sensor",
    "Return_Air_Temperature_Sensor": "return air temp sensor",
    "Leaving_Hot_Water_Temperature_Sensor": "hot water leaving temp sensor",
    "Hot_Water_Supply_Temperature_Sensor": "hot water leaving supply temp sensor",
    "Leaving_Hot_Water_Temperature_Setpoint": "hot water leaving temp sp",
    "Supply_Hot_Water_Temperature_Setpoint": "hot water leaving supply temp sp",
    "Entering_Hot_Water_Temperature_Sensor": "hot water entering temp sensor",
    "Hot_Water_Return_Temperature_Sensor": "hot water return temp sensor",
    "Speed_Command": "speed cmd",
    "Frequency_Command": "freq cmd",
    "Valve_Position_Command": "valve position cmd",
    "Valve_Command": "valve cmd",
    "Enable_Command": "enable cmd",
}
#: Brick equipment classes and the tags they give their points.
EQUIPMENT_TAGS = {
    "Hot_Water_Pump": "hot water pump",
    "Water_Pump": "water pump",
    "Pump": "pump",
    "Hot_Water_Valve": "hot water valve",
    "Water_Valve": "water valve",
    "Heating_Valve": "heating valve",
    "Valve": "valve",
    "Hot_Water_Coil": "hot water heating coil",
    "Heating_Coil": "heating coil",
    "Supply_Fan": "discharge fan",
    "Fan": "fan",
    "Variable_Frequency_Drive": "vfd",
}
#: A class whose name ends so is a point, known or not.
POINT_SUFFIXES = ("_Sensor", "_Setpoint", "_Command", "_Status", "_Alarm", "_Parameter")

#: QUDT units and Loopcheck's names of them.
UNITS = {"DEG_C": "degC", "DEG_F": "degF", "K": "K", "PERCENT": "%", "M3-PER-HR": "m3/h"}

_PREFIXES = """PREFIX brick: <https://brickschema.org/schema/Brick#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
"""
#: Each entity with its classes, a class the model makes a subclass of another with that one.
_CLASSES = _PREFIXES + "SELECT ?e ?c WHERE { ?e a/rdfs:subClassOf* ?c . }"
#: Points and the equipment they are points of, in either direction.
_POINTS = (
    _PREFIXES + "SELECT ?p ?e WHERE { { ?p brick:isPointOf ?e } UNION { ?e brick:hasPoint ?p } }"
)
#: Equipment that is part of, or feeds, other equipment.
_PARTS = _PREFIXES + (
    "SELECT ?part ?whole WHERE { { ?part brick:isPartOf ?whole } UNION { ?whole brick:hasPart "
    "?part } UNION { ?part brick:feeds ?whole } UNION { ?whole brick:isFedBy ?part } }"
)
_LABELS = _PREFIXES + "SELECT ?e ?l WHERE { ?e rdfs:label ?l }"
_UNITS = _PREFIXES + "SELECT ?e ?u WHERE { ?e brick:hasUnit ?u }"


class BrickError(LoopcheckError):
    code = "brick_invalid"


def _local(uri) -> str:
    text = str(uri)
    return text.rsplit("#", 1)[-1] if "#" in text else text.rstrip("/").rsplit("/", 1)[-1]


def _brick_classes(graph: Graph) -> dict:
    """entity -> the local names of its Brick classes (direct ones first)."""
    out: dict = defaultdict(list)
    direct = {(e, c) for e, _, c in graph.triples((None, RDF.type, None))}
    rows = sorted(graph.query(_CLASSES), key=lambda r: ((r.e, r.c) not in direct, str(r.c)))
    for row in rows:
        if str(row.c).startswith(str(BRICK)) and _local(row.c) not in out[row.e]:
            out[row.e].append(_local(row.c))
    return out


def _first(names: list[str], table) -> str | None:
    return next((n for n in names if n in table), None)


def _is_point(names: list[str]) -> bool:
    return bool(_first(names, CLASS_TAGS)) or any(n.endswith(POINT_SUFFIXES) for n in names)


def parse(text: str | bytes) -> Graph:
    graph = Graph()
    try:
        graph.parse(data=text, format="turtle")
    except (SyntaxError, ValueError, IndexError, KeyError, TypeError, AttributeError) as exc:
        # rdflib's BadSyntax is a SyntaxError; a text cut short makes its reader hit the end.
        raise BrickError(f"the Brick model is not Turtle that can be read: {exc}") from None
    return graph


class _Model:
    """The parts of a parsed graph that ``read`` needs, each query run once."""

    def __init__(self, graph: Graph):
        self.classes = _brick_classes(graph)
        self.labels = {r.e: str(r.l) for r in graph.query(_LABELS)}
        self.units = {r.e: r.u for r in graph.query(_UNITS)}
        self.point_of: dict = {}
        for r in graph.query(_POINTS):
            self.point_of.setdefault(r.p, r.e)
        self.parents: dict = defaultdict(set)
        for r in graph.query(_PARTS):
            self.parents[r.part].add(r.whole)

    def name(self, entity) -> str:
        return self.labels.get(entity) or _local(entity)

    def unit(self, entity) -> str:
        unit = self.units.get(entity)
        return UNITS.get(_local(unit), _local(unit)) if unit is not None else ""

    def ahu_of(self, equip, ahus: set):
        """The air handling unit that ``equip`` is (part of, or feeds), or None."""
        seen, todo = set(), [equip]
        while todo:
            e = todo.pop()
            if e in ahus:
                return e
            if e not in seen:
                seen.add(e)
                todo.extend(sorted(self.parents.get(e, ())))
        return None

    def point(self, entity, names: list[str]) -> roles.Point:
        equip = self.point_of.get(entity)
        cls = _first(names, CLASS_TAGS)
        tags = set(CLASS_TAGS[cls].split()) if cls else set()
        equip_cls = _first(self.classes.get(equip, []), EQUIPMENT_TAGS) if equip else None
        if equip_cls:
            tags |= set(EQUIPMENT_TAGS[equip_cls].split())
        return roles.Point(
            id=str(entity),
            name=self.name(entity),
            tags=frozenset(tags),
            unit=self.unit(entity),
            kind=cls or (names[0] if names else ""),
            equip=str(equip) if equip is not None else "",
        )


def read(text: str | bytes) -> dict:
    """The loops of a Brick model (``roles.find_loops``' answer, ``source`` "brick")."""
    model = _Model(parse(text))
    ahus = {e for e, names in model.classes.items() if _first(names, AHU_CLASSES)}
    units = {a: roles.Unit(id=str(a), name=model.name(a)) for a in sorted(ahus, key=str)}
    loose: list[dict] = []
    candidates = set(model.point_of) | {e for e, n in model.classes.items() if _is_point(n)}
    for entity in sorted(candidates, key=str):
        names = model.classes.get(entity, [])
        point = model.point(entity, names)
        if isinstance(entity, BNode):
            reason = "a blank node has no id a BMS can map back: give it a URI"
        elif not _first(names, CLASS_TAGS):
            shown = f"brick:{names[0]}" if names else "no Brick class"
            reason = f"its class ({shown}) has no role in a loop"
        else:
            equip = model.point_of.get(entity)
            ahu = model.ahu_of(equip, ahus) if equip is not None else None
            if ahu is not None:
                units[ahu].points.append(point)
                if equip != ahu:
                    units[ahu].parts[str(equip)] = model.name(equip)
                continue
            reason = (
                "it is a point of no equipment (brick:isPointOf)"
                if equip is None
                else "its equipment is no part of an air handling unit and feeds none"
            )
        loose.append({**roles._point_dict(point), "reason": reason})
    return roles.find_loops(list(units.values()), loose, source="brick")


# --------------------------------------------------------------------------- export


def _role_predicate(role: str):
    return {"y": LC.controlledVariable, "u": LC.actuatorCommand, "r": LC.setpoint}.get(
        role, LC.disturbance
    )


def _add_point(g: Graph, loop: dict, role: str) -> URIRef:
    brick = roles.known_point(loop, "brick", role)
    haystack = roles.known_point(loop, "haystack", role)
    rule = roles.rule_of(loop, role)
    node = URIRef(brick["id"]) if brick else LC[f"loop-{loop['id']}-{role.replace(':', '-')}"]
    cls = (brick or {}).get("kind") or (rule.brick if rule else "Point")
    g.add((node, RDF.type, BRICK[cls]))
    about = roles.described(loop, role)
    g.add((node, RDFS.label, Literal(about["name"] or role)))
    unit = next((k for k, v in UNITS.items() if v == about["unit"]), None)
    if unit:
        g.add((node, BRICK.hasUnit, UNIT[unit]))
    if brick and brick.get("equip"):
        g.add((node, BRICK.isPointOf, URIRef(brick["equip"])))
    if haystack:
        g.add((node, LC.haystackId, Literal(haystack["id"])))
    if role.startswith("d:"):
        g.add((node, LC.drivesInput, Literal(role[2:])))
    return node


def _add_result(g: Graph, node, result: dict | None) -> None:
    if not result:
        return
    if result.get("status"):
        g.add((node, LC.status, Literal(result["status"])))
    for key, pred in (("eta_mean", LC.etaMean), ("eta_worst", LC.etaWorst)):
        if result.get(key) is not None:
            g.add((node, pred, Literal(float(result[key]), datatype=XSD.double)))
    if result.get("assessment") is not None:
        g.add((node, LC.assessment, Literal(int(result["assessment"]))))
    if result.get("assessed_at"):
        g.add((node, LC.assessedAt, Literal(result["assessed_at"], datatype=XSD.dateTime)))
    suggestion = result.get("suggestion")
    if suggestion:
        s = BNode()
        g.add((node, LC.suggestion, s))
        g.add((s, RDF.type, LC.Suggestion))
        for key in ("kp", "ti", "td"):
            if suggestion.get(key) is not None:
                g.add((s, LC[key], Literal(float(suggestion[key]), datatype=XSD.double)))
        g.add((s, LC.recommended, Literal(bool(suggestion.get("recommended")))))


def write(loops: list[dict]) -> str:
    """Turtle of ``loops``: each {"id", "name", "system_type", "kind", "points" (the record's:
    {role: {"name", "unit"}}), "brick" and "haystack" (what each import found: {"id", "equipment", "actuator", "points": {role: {"id", "name",
    "unit", "kind", "equip"}}} or None), "result" ({"status", "eta_mean", "eta_worst",
    "assessment", "assessed_at", "suggestion": {"kp", "ti", "td", "recommended"}} or None)}.
    Points that no Brick model named get a URI in the Loopcheck namespace (a Haystack id is
    kept as ``lc:haystackId``) and the Brick class of their role."""
    g = Graph()
    g.bind("brick", BRICK)
    g.bind("unit", UNIT)
    g.bind("lc", LC)
    for loop in loops:
        node = LC[f"loop-{loop['id']}"]
        g.add((node, RDF.type, LC.ControlLoop))
        g.add((node, RDFS.label, Literal(loop["name"])))
        g.add((node, LC.loopId, Literal(int(loop["id"]))))
        if loop.get("system_type"):
            g.add((node, LC.systemType, Literal(loop["system_type"])))
        brick, haystack = loop.get("brick") or {}, loop.get("haystack") or {}
        if brick.get("id"):
            g.add((node, LC.brickEntity, URIRef(brick["id"])))
        if haystack.get("id"):
            g.add((node, LC.haystackId, Literal(haystack["id"])))
        equipment = brick.get("equipment")
        if equipment:
            g.add((URIRef(equipment["id"]), RDF.type, BRICK.AHU))
            g.add((URIRef(equipment["id"]), RDFS.label, Literal(equipment["name"])))
            g.add((node, LC.ofEquipment, URIRef(equipment["id"])))
        for role in roles.export_roles(loop):
            g.add((node, _role_predicate(role), _add_point(g, loop, role)))
        _add_result(g, node, loop.get("result"))
    return g.serialize(format="turtle")
