"""Loops from a building's semantic model: the test AHU with its reheater as Brick (Turtle) and
as Project Haystack (JSON and Zinc) gives the same loops with the same point roles, names what
it cannot place by id, refuses broken files with what is wrong, and writes loops back as Brick
that the Loopcheck shapes accept and as a Haystack grid that reads back with its refs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from phable.io.ph_json import ph_from_json
from rdflib import Graph, Literal, URIRef

from assessment.semantic import brick, haystack, roles, shapes

MODELS = Path(__file__).resolve().parents[1] / "semantic"
BRICK_TEXT = (MODELS / "ahu_reheater.ttl").read_text()


@pytest.fixture(scope="module")
def found() -> dict:
    return {
        "brick": brick.read(BRICK_TEXT),
        "json": haystack.read((MODELS / "ahu_reheater.json").read_text(), "json"),
        "zinc": haystack.read((MODELS / "ahu_reheater.zinc").read_text(), "zinc"),
    }


def _shape(result: dict) -> list:
    """The loops as a BMS sees them: name, system type, per role the point's name and unit."""
    return [
        (
            lp["name"],
            lp["system_type"],
            {role: (p["name"], p["unit"]) for role, p in sorted(lp["points"].items())},
        )
        for lp in result["loops"]
    ]


def test_brick_json_and_zinc_give_the_same_loops_with_the_same_roles(found):
    expected = [
        (
            "AHU-1 reheater pump loop",
            "reheater-pump-loop",
            {
                "d:T_air_in": ("AHU1.T_mixed_air", "degC"),
                "r": ("AHU1.T_supply_air_sp", "degC"),
                "u": ("AHU1.HC.pump_speed", "%"),
                "y": ("AHU1.T_supply_air", "degC"),
            },
        ),
        (
            "AHU-1 reheater valve loop",
            "reheater-valve-loop",
            {
                "d:T_supply": ("AHU1.HC.T_primary", "degC"),
                "r": ("AHU1.HC.T_forward_sp", "degC"),
                "u": ("AHU1.HC.valve", "%"),
                "y": ("AHU1.HC.T_forward", "degC"),
            },
        ),
    ]
    assert _shape(found["brick"]) == expected
    assert _shape(found["json"]) == _shape(found["zinc"]) == expected


def test_each_loop_and_point_keeps_the_models_own_id(found):
    pump = found["brick"]["loops"][0]
    assert pump["id"] == "urn:example:building1#AHU1_HC_Pump"  # named by its actuator
    assert pump["equipment"] == {"id": "urn:example:building1#AHU1", "name": "AHU-1"}
    assert pump["points"]["y"]["id"] == "urn:example:building1#AHU1_SAT"
    assert pump["points"]["y"]["kind"] == "Supply_Air_Temperature_Sensor"
    valve = found["json"]["loops"][1]
    assert valve["id"] == "ahu1-hc-valve" and valve["equipment"]["id"] == "ahu1"
    assert valve["points"]["u"]["id"] == "ahu1-hc-valve-cmd"
    assert valve["points"]["u"]["equip"] == "ahu1-hc-valve"
    assert found["json"]["loops"] == found["zinc"]["loops"]


def test_what_cannot_be_placed_is_named_by_id_with_the_reason(found):
    unplaced = {u["id"]: u["reason"] for u in found["brick"]["unplaced"]}
    assert set(unplaced) == {
        "urn:example:building1#AHU1_OAT",
        "urn:example:building1#AHU1_RAT",
        "urn:example:building1#VAV1_ZAT",
    }
    # The vendor's subclass of an outside air sensor is one, a second candidate of a role.
    assert (
        "a second point for the air temperature entering the coil"
        in unplaced["urn:example:building1#AHU1_OAT"]
    )
    assert (
        "no role of a loop fits its tags (air return sensor temp)"
        in unplaced["urn:example:building1#AHU1_RAT"]
    )
    assert "brick:Zone_Air_Temperature_Sensor" in unplaced["urn:example:building1#VAV1_ZAT"]
    ids = {u["id"]: u["reason"] for u in found["json"]["unplaced"]}
    assert set(ids) == {"ahu1-oat", "ahu1-rat", "vav1-zat"}
    assert "@vav1 leads to no ahu equipment" in ids["vav1-zat"]


def test_a_loop_without_its_actuator_is_not_made_and_its_points_say_why():
    text = BRICK_TEXT.split("bldg:AHU1_HC_Pump_Speed")[0]  # no pump command, no valve points
    result = brick.read(text)
    assert [lp["kind"] for lp in result["loops"]] == []
    why = {u["id"]: u["reason"] for u in result["unplaced"]}
    assert "which lacks the hot-water pump's speed command" in why["urn:example:building1#AHU1_SAT"]


@pytest.mark.parametrize(
    ("read", "message"),
    [
        (lambda: brick.read("bldg:AHU1 a brick:AHU ."), "not Turtle that can be read"),
        (lambda: haystack.read("{", "json"), "not JSON"),
        (lambda: haystack.read('{"rows": 3}', "json"), "not a grid"),
        (lambda: haystack.read("ver:3.0\nid\n@a b c", "zinc"), "not a zinc grid"),
        (lambda: haystack.read("", "csv"), "format must be json or zinc"),
    ],
)
def test_a_broken_model_is_refused_with_what_is_wrong(read, message):
    with pytest.raises((brick.BrickError, haystack.HaystackError)) as caught:
        read()
    assert message in caught.value.message


def _export_dicts(found) -> list[dict]:
    """The loops as the web app hands them to the writers: both imports and a result."""
    out = []
    for k, (b, h) in enumerate(zip(found["brick"]["loops"], found["json"]["loops"], strict=True)):
        out.append(
            {
                "id": 10 + k,
                "name": b["name"],
                "kind": b["kind"],
                "system_type": b["system_type"],
                "brick": b,
                "haystack": h if k == 0 else None,  # the valve loop came from Brick alone
                "result": {
                    "status": "fine",
                    "eta_mean": 0.8,
                    "eta_worst": 0.6,
                    "assessment": 7,
                    "assessed_at": "2026-12-24T10:00:00+00:00",
                    "suggestion": {"kp": 12.0, "ti": 240.0, "td": 0.0, "recommended": True},
                },
            }
        )
    return out


def test_the_brick_export_keeps_the_ids_and_meets_the_shapes(found):
    text = brick.write(_export_dicts(found))
    conforms, report = shapes.validate(text)
    assert conforms, report
    g = Graph().parse(data=text, format="turtle")
    loop = brick.LC["loop-10"]
    y = g.value(loop, brick.LC.controlledVariable)
    assert y == URIRef("urn:example:building1#AHU1_SAT")
    assert g.value(y, brick.LC.haystackId) == Literal("ahu1-sat")
    assert g.value(loop, brick.LC.brickEntity) == URIRef("urn:example:building1#AHU1_HC_Pump")
    assert g.value(loop, brick.LC.haystackId) == Literal("ahu1-hc-pump")
    assert float(g.value(g.value(loop, brick.LC.suggestion), brick.LC.kp)) == 12.0


def test_an_export_against_the_shapes_fails_when_a_figure_is_wrong(found):
    loops = _export_dicts(found)
    loops[0]["result"]["eta_mean"] = -1.0
    loops[1]["result"]["status"] = "splendid"
    conforms, report = shapes.validate(brick.write(loops))
    assert not conforms
    assert "etaMean" in report and "status" in report


def test_the_haystack_export_reads_back_with_every_id(found):
    text = haystack.write(_export_dicts(found))
    grid = ph_from_json(json.loads(text))
    rows = {r["id"].val: r for r in grid.rows}
    pump = rows["loopcheck.loop.10"]
    assert pump["loopcheckYRef"].val == "ahu1-sat" and pump["equipRef"].val == "ahu1"
    assert pump["loopcheckEntityRef"].val == "ahu1-hc-pump"
    assert pump["brickUri"].val == "urn:example:building1#AHU1_HC_Pump"
    assert pump["loopcheckEtaMean"].val == 0.8 and pump["loopcheckSuggestedKp"].unit == "%/K"
    valve = rows["loopcheck.loop.11"]  # Brick only: its points get ids and markers of their role
    y = rows[valve["loopcheckYRef"].val]
    assert y["brickUri"].val == "urn:example:building1#AHU1_HC_HWLT"
    assert {"hot", "water", "leaving", "temp", "sensor"} <= set(y)


_BRICK_TAG_NAMES = {"temperature": "temp", "setpoint": "sp", "command": "cmd", "frequency": "freq"}


@pytest.fixture(scope="module")
def ontology() -> Graph:
    brickschema = pytest.importorskip("brickschema")
    path = Path(brickschema.__file__).parent / "ontologies" / "1.4" / "Brick.ttl"
    return Graph().parse(path, format="turtle")


@pytest.mark.slow
def test_every_brick_class_of_the_tables_is_in_the_ontology_with_its_tags(ontology):
    """The Brick 1.4 ontology that the brickschema package ships: each class the readers and
    the export name exists, and each tag the ontology gives a point class is among ours."""
    tag = URIRef(str(brick.BRICK) + "hasAssociatedTag")
    named = {
        *brick.CLASS_TAGS,
        *brick.EQUIPMENT_TAGS,
        *brick.AHU_CLASSES,
        *(r.brick for k in roles.LOOP_KINDS for r in k.rules),
    }
    missing = [c for c in named if (brick.BRICK[c], None, None) not in ontology]
    assert missing == []
    for cls, ours in brick.CLASS_TAGS.items():
        theirs = {
            str(t).rsplit("#", 1)[-1].lower() for t in ontology.objects(brick.BRICK[cls], tag)
        }
        theirs = {_BRICK_TAG_NAMES.get(t, t) for t in theirs} - {"point"}
        assert theirs <= set(ours.split()), cls
