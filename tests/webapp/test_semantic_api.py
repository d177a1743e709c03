"""A site's loops imported from the test AHU's Brick model and Haystack export through the API,
assessed, and exported again as Brick and Haystack: the same loops from either model, every id
kept from import to export, the identity in the loop, assessment and league answers, and bad
input answered 400 with the field."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.test import Client
from phable.io.ph_json import ph_from_json
from rdflib import Graph, Literal, URIRef

from assessment.semantic import brick, shapes
from tests.webapp.harness import make_done_assessment
from webapp.loops.models import Loop

MODELS = Path(__file__).resolve().parents[1] / "semantic"
PUMP = "urn:example:building1#AHU1_HC_Pump"


def client_for(user) -> Client:
    c = Client()
    c.force_login(user)
    return c


def upload(c: Client, site, name: str, **extra):
    data = (MODELS / name).read_bytes()
    return c.post(
        "/api/v1/semantic/import/",
        {"site": site.pk, "file": SimpleUploadedFile(name, data), **extra},
    )


@pytest.fixture
def imported(people):
    """The test AHU imported from Brick, then from the Haystack JSON and Zinc exports."""
    c = client_for(people.engineer)
    answers = [upload(c, people.site_a, n) for n in ("ahu_reheater.ttl", "ahu_reheater.json")]
    answers.append(upload(c, people.site_a, "ahu_reheater.zinc"))
    return c, answers


def test_brick_then_haystack_give_the_same_loops_and_both_ids(people, imported):
    c, (from_brick, from_json, from_zinc) = imported
    assert from_brick.status_code == 201, from_brick.content
    report = from_brick.json()
    assert [(lp["name"], lp["created"]) for lp in report["loops"]] == [
        ("AHU-1 reheater pump loop", True),
        ("AHU-1 reheater valve loop", True),
    ]
    assert {u["id"] for u in report["unplaced"]} == {
        "urn:example:building1#AHU1_OAT",
        "urn:example:building1#AHU1_RAT",
        "urn:example:building1#VAV1_ZAT",
    }
    assert "bundled defaults" in report["controller"]
    # The Haystack exports find the same loops: no new one, each given its Haystack ids.
    for answer in (from_json, from_zinc):
        assert answer.status_code == 200, answer.content
        assert [lp["created"] for lp in answer.json()["loops"]] == [False, False]
    assert Loop.objects.filter(site=people.site_a).count() == 2
    pump = Loop.objects.get(brick_uri=PUMP)
    assert pump.haystack_id == "ahu1-hc-pump" and pump.system_type == "reheater-pump-loop"
    assert pump.points["y"] == {"name": "AHU1.T_supply_air", "unit": "degC"}
    assert pump.points["disturbances"] == [
        {"name": "AHU1.T_mixed_air", "unit": "degC", "variable": "T_air_in"}
    ]
    assert pump.controller["kp"] == 11.25  # the bundled type's internal PI until recorded
    ident = c.get(f"/api/v1/loops/{pump.pk}/").json()["identity"]
    assert ident["brick_uri"] == PUMP and ident["haystack_id"] == "ahu1-hc-pump"
    assert ident["points"]["u"] == {
        "name": "AHU1.HC.pump_speed",
        "brick": "urn:example:building1#AHU1_HC_Pump_Speed",
        "haystack": "ahu1-hc-pump-speed",
    }


def test_import_assess_export_keeps_every_id(people, imported):
    c, _ = imported
    pump = Loop.objects.get(brick_uri=PUMP)
    done = make_done_assessment(people.site_a, people.engineer, name="pump loop run")
    r = c.post(
        f"/api/v1/loops/{pump.pk}/link/", {"assessment": done.pk}, content_type="application/json"
    )
    assert r.status_code == 201, r.content
    # The assessment's answers name the loop by its identity.
    detail = c.get(f"/api/v1/assessments/{done.pk}/").json()
    assert detail["loop"]["brick_uri"] == PUMP and detail["loop"]["id"] == pump.pk
    assert c.get(f"/api/v1/assessments/{done.pk}/results/").json()["loop"] == detail["loop"]
    rows = list(
        csv.DictReader(
            io.StringIO(c.get(f"/api/v1/assessments/{done.pk}/kpis/?format=csv").content.decode())
        )
    )
    assert rows[0]["loop_brick_uri"] == PUMP and rows[0]["point_y_haystack"] == "ahu1-sat"
    league = c.get(f"/loops/league.csv?site={people.site_a.pk}").content.decode()
    row = next(r for r in csv.DictReader(io.StringIO(league)) if r["brick_uri"] == PUMP)
    assert (
        "y=urn:example:building1#AHU1_SAT" in row["point_ids"]
        and row["haystack_id"] == "ahu1-hc-pump"
    )

    # Brick: every id of both imports, the results, and the shapes met.
    r = c.get(f"/api/v1/semantic/export/brick/?site={people.site_a.pk}")
    assert r.status_code == 200 and r["Content-Type"].startswith("text/turtle")
    text = r.content.decode()
    conforms, report = shapes.validate(text)
    assert conforms, report
    g = Graph().parse(data=text, format="turtle")
    node = brick.LC[f"loop-{pump.pk}"]
    assert g.value(node, brick.LC.brickEntity) == URIRef(PUMP)
    assert g.value(node, brick.LC.haystackId) == Literal("ahu1-hc-pump")
    for role, pred in (
        ("y", brick.LC.controlledVariable),
        ("u", brick.LC.actuatorCommand),
        ("r", brick.LC.setpoint),
    ):
        point = pump.semantic["brick"]["points"][role]
        assert g.value(node, pred) == URIRef(point["id"])
        assert g.value(URIRef(point["id"]), brick.LC.haystackId) == Literal(
            pump.semantic["haystack"]["points"][role]["id"]
        )
    assert float(g.value(node, brick.LC.etaMean)) == pytest.approx(done.summary["eta"]["mean"])
    assert int(g.value(node, brick.LC.assessment)) == done.pk
    suggested = g.value(node, brick.LC.suggestion)
    assert float(g.value(suggested, brick.LC.kp)) == pytest.approx(done.summary["suggestion"]["kp"])

    # Haystack: the same ids, the refs to the points, and the results.
    r = c.get(f"/api/v1/semantic/export/haystack/?site={people.site_a.pk}")
    assert r.status_code == 200 and r["Content-Type"].startswith("application/json")
    rows = {row["id"].val: row for row in ph_from_json(json.loads(r.content)).rows}
    loop_row = rows[f"loopcheck.loop.{pump.pk}"]
    assert loop_row["loopcheckEntityRef"].val == "ahu1-hc-pump"
    assert loop_row["brickUri"].val == PUMP
    assert loop_row["loopcheckYRef"].val == "ahu1-sat" and loop_row["equipRef"].val == "ahu1"
    assert rows["ahu1-sat"]["brickUri"].val == "urn:example:building1#AHU1_SAT"
    assert loop_row["loopcheckEtaMean"].val == pytest.approx(done.summary["eta"]["mean"])
    assert loop_row["loopcheckStatus"] == row["status"]


def test_a_loop_made_by_hand_is_exported_with_ids_of_its_own(people):
    from webapp.loops import records

    loop = records.create(
        {"name": "Zone 3", "kp": 2, "ti": 600, "y_point": "Z3.T", "u_point": "Z3.valve"},
        people.site_a,
        people.engineer,
    )
    c = client_for(people.viewer)
    text = c.get(f"/api/v1/semantic/export/brick/?site={people.site_a.pk}").content.decode()
    conforms, report = shapes.validate(text)
    assert conforms, report
    g = Graph().parse(data=text, format="turtle")
    y = g.value(brick.LC[f"loop-{loop.pk}"], brick.LC.controlledVariable)
    assert str(g.value(y, URIRef("http://www.w3.org/2000/01/rdf-schema#label"))) == "Z3.T"


@pytest.mark.parametrize(
    ("name", "data", "extra", "field", "message"),
    [
        ("m.ttl", b"@prefix x: <y> . x:a x:b", {}, "file", "not Turtle that can be read"),
        ("m.json", b"[1, 2", {}, "file", "not JSON"),
        ("m.txt", b"ver:3.0", {}, "file", "does not say it"),
        ("m.zinc", b"ver:3.0", {"format": "csv"}, "file", "format must be one of"),
        ("m.json", b"\xff\xfe", {}, "file", "not UTF-8"),
    ],
)
def test_a_bad_model_is_answered_400_with_the_field(people, name, data, extra, field, message):
    c = client_for(people.engineer)
    r = c.post(
        "/api/v1/semantic/import/",
        {"site": people.site_a.pk, "file": SimpleUploadedFile(name, data), **extra},
    )
    assert r.status_code == 400 and message in r.json()[field][0], r.content


def test_a_bad_controller_field_is_named(people):
    r = upload(client_for(people.engineer), people.site_a, "ahu_reheater.ttl", kp="-3")
    assert r.status_code == 400 and "kp" in r.json()
    assert not Loop.objects.exists()


def test_who_may_import_and_export(people):
    assert upload(client_for(people.viewer), people.site_a, "ahu_reheater.ttl").status_code == 403
    r = upload(client_for(people.outsider), people.site_a, "ahu_reheater.ttl")
    assert r.status_code == 400 and r.json()["site"] == ["no such site"]
    r = client_for(people.outsider).get(f"/api/v1/semantic/export/brick/?site={people.site_a.pk}")
    assert r.status_code == 404
    r = client_for(people.viewer).get(f"/api/v1/semantic/export/csv/?site={people.site_a.pk}")
    assert r.status_code == 404


def test_a_loop_of_the_same_name_from_another_entity_is_not_overwritten(people):
    from webapp.loops import records

    other = records.create(
        {"name": "AHU-1 reheater pump loop", "kp": 2, "ti": 600, "y_point": "X.T"},
        people.site_a,
        people.engineer,
    )
    Loop.objects.filter(pk=other.pk).update(brick_uri="urn:example:elsewhere#pump")
    r = upload(client_for(people.engineer), people.site_a, "ahu_reheater.ttl")
    report = r.json()
    assert [lp["name"] for lp in report["loops"]] == ["AHU-1 reheater valve loop"]
    clash = next(u for u in report["unplaced"] if u["id"] == PUMP)
    assert "of another brick entity (urn:example:elsewhere#pump)" in clash["reason"]
