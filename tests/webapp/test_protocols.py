"""Acceptance protocols through the test client: criteria edited (a bad value refused at its
pointer), a protocol drafted on a done run, read by a viewer who cannot accept it, accepted by
the engineer (the PDF carries the verdicts and the content hash), an edit of the signed
protocol refused, an amendment as version 2, and the API's check of a PDF."""

from __future__ import annotations

import io

import pypdf
import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from rest_framework.authtoken.models import Token

from tests.webapp.harness import fmu_bytes, make_done_assessment, make_system_model
from webapp.measured import trendfile
from webapp.protocols import content
from webapp.protocols.models import CriteriaSet, Protocol, SignedError

pytestmark = pytest.mark.django_db


@pytest.fixture
def done(people):
    return make_done_assessment(people.site_a, people.engineer)


def _client(client, user):
    client.force_login(user)
    return client


def _text(pdf: bytes) -> str:
    return " ".join(p.extract_text() for p in pypdf.PdfReader(io.BytesIO(pdf)).pages)


def test_criteria_are_edited_and_a_bad_value_is_refused_at_its_pointer(client, people, done):
    c = _client(client, people.engineer)
    url = f"/protocols/criteria/assessment/{done.pk}/"
    page = c.get(url)
    assert page.status_code == 200 and b"settling_time" in page.content
    bad = c.post(url, {"name": "Spec", "c0-threshold": "abc"})
    assert bad.status_code == 400
    assert b"/acceptance/criteria/0/threshold" in bad.content
    assert not CriteriaSet.objects.exists()
    ok = c.post(
        url,
        {
            "name": "Spec",
            "c0-threshold": "4",
            "c0-unit": "min",
            "new-kpi": "eta",
            "new-threshold": "0.5",
        },
    )
    assert ok.status_code == 302
    saved = CriteriaSet.objects.get(assessment=done).acceptance
    assert saved["name"] == "Spec"
    assert saved["criteria"][0]["threshold"] == 4.0 and saved["criteria"][0]["unit"] == "min"
    assert saved["criteria"][-1]["kpi"] == "eta" and saved["criteria"][-1]["unit"] == "1"
    viewer = _client(client, people.viewer)
    assert viewer.post(url, {"c0-threshold": "5"}).status_code == 403


def test_a_protocol_is_accepted_signed_refuses_edits_and_is_amended(client, people, done):
    CriteriaSet.objects.create(
        site=people.site_a,
        assessment=done,
        acceptance={"criteria": [{"kpi": "settling_time", "threshold": 1, "unit": "min"}]},
    )
    eng = _client(client, people.engineer)
    created = eng.post("/protocols/new/", {"assessment": done.pk})
    p = Protocol.objects.get()
    assert created.url == f"/protocols/{p.pk}/"
    document = eng.get(f"/protocols/{p.pk}/document/").content.decode()
    assert "DRAFT: not accepted" in document and "settling time &lt;= 1 min" in document

    client.logout()
    viewer = _client(client, people.viewer)
    assert viewer.get(f"/protocols/{p.pk}/").status_code == 200
    assert viewer.post(f"/protocols/{p.pk}/accept/", {"result": "accepted"}).status_code == 403

    client.logout()
    eng = _client(client, people.engineer)
    missing = eng.post(f"/protocols/{p.pk}/accept/", {"result": "accepted_with_remarks"})
    assert missing.status_code == 400  # remarks must say what they are
    accepted = eng.post(
        f"/protocols/{p.pk}/accept/",
        {"result": "accepted_with_remarks", "remarks": "Retune before the heating season."},
    )
    assert accepted.status_code == 302
    p.refresh_from_db()
    assert p.signed and p.accepted_by == people.engineer and len(p.content_sha256) == 64
    assert set(p.evidence) == {"config", "results", "time series"}

    pdf = eng.get(f"/protocols/{p.pk}/pdf/")
    assert pdf["Content-Type"] == "application/pdf"
    text = _text(pdf.content).replace("\n", "")
    assert p.content_sha256 in text
    assert "FAIL" in text and "Accepted with remarks" in text
    assert "Retune before the heating season." in text

    refused = eng.post(f"/protocols/{p.pk}/edit/", {"remarks": "changed"})
    assert refused.status_code == 409
    assert b"a signed protocol cannot be edited" in refused.content
    p.remarks = "changed"
    with pytest.raises(SignedError):
        p.save()
    p.refresh_from_db()
    assert p.remarks == "Retune before the heating season."

    eng.post(f"/protocols/{p.pk}/amend/")
    v2 = Protocol.objects.get(previous=p)
    assert (v2.number, v2.version, v2.signed) == (p.number, 2, False)
    again = eng.post(f"/protocols/{p.pk}/amend/")
    assert again.status_code == 409  # one amendment per version
    amended_doc = eng.get(f"/protocols/{v2.pk}/document/").content.decode()
    assert f"amends version 1 (SHA-256 {p.content_sha256[:16]}" in amended_doc

    # the API checks a PDF against the signed one, for a viewer too; other sites see nothing
    token = Token.objects.create(user=people.viewer)
    api = {"HTTP_AUTHORIZATION": f"Token {token.key}"}
    url = f"/api/v1/protocols/{p.pk}/verify"
    same = client.post(url, {"file": io.BytesIO(pdf.content)}, **api).json()
    assert same["matches"] is True and same["sha256"] == p.pdf_sha256
    other = client.post(url, {"file": io.BytesIO(pdf.content + b"%")}, **api).json()
    assert other["matches"] is False and other["matches_version"] is None
    by_hash = client.get(f"{url}?sha256={p.pdf_sha256}", **api).json()
    assert by_hash["matches"] is True
    assert client.get(f"{url}?sha256=xyz", **api).status_code == 400
    on_v2 = client.get(f"/api/v1/protocols/{v2.pk}/verify?sha256={p.pdf_sha256}", **api).json()
    assert on_v2["matches"] is False and on_v2["matches_version"] == 1
    assert client.get(f"/api/v1/protocols/{p.pk}/", **api).json()["status"] == "signed"
    outsider = Token.objects.create(user=people.outsider)
    assert client.get(url, HTTP_AUTHORIZATION=f"Token {outsider.key}").status_code == 404

    # a viewer (the facility manager) downloads the signed PDF, the same bytes, and amends nothing
    client.logout()
    viewer = _client(client, people.viewer)
    download = viewer.get(f"/protocols/{p.pk}/pdf/")
    assert download.status_code == 200 and download["Content-Type"] == "application/pdf"
    assert download.content == pdf.content
    assert viewer.post(f"/protocols/{v2.pk}/edit/", {"remarks": "x"}).status_code == 403
    assert viewer.post(f"/protocols/{v2.pk}/amend/").status_code == 403


def test_a_measured_step_test_is_judged_by_the_same_criteria(client, people, done, tmp_path):
    # a trend at 10 s: the setpoint steps 19 -> 21 degC at 600 s, y follows it 240 s later
    lines = ["time;Sollwert [degC];Ist [degC];Pumpe [%]"]
    for k in range(0, 3600, 10):
        r = 19.0 if k < 600 else 21.0
        y = 19.0 if k < 840 else 21.0
        lines.append(f"2026-03-02T08:{k // 60:02d}:{k % 60:02d}+00:00;{r};{y};40")
    path = tmp_path / "step.csv"
    path.write_text("\n".join(lines) + "\n")
    model = make_system_model(people.site_a, people.engineer, data=fmu_bytes("reheater"))
    trend = trendfile.store_trend(
        people.site_a,
        model,
        "step test",
        SimpleUploadedFile(path.name, path.read_bytes()),
        people.engineer,
        options=trendfile.options_of({"step": 10.0, "max_gap": 60.0}),
    )
    trend.mapping = {
        "Sollwert": {"variable": "T_air_out", "unit": "degC"},
        "Ist": {"variable": "T_air_out", "unit": "degC"},
        "Pumpe": {"variable": "pump_speed", "unit": "%"},
    }
    trend.save()
    CriteriaSet.objects.create(
        site=people.site_a,
        assessment=done,
        acceptance={"criteria": [{"kpi": "settling_time", "threshold": 5, "unit": "min"}]},
    )
    eng = _client(client, people.engineer)
    eng.post("/protocols/new/", {"assessment": done.pk})
    p = Protocol.objects.get()
    loop = {"r": "Sollwert", "y": "Ist", "u": "Pumpe", "window": "1800", "min_size": "0.5"}
    bad = eng.post(f"/protocols/{p.pk}/edit/", {"trend": trend.pk, **loop, "y": "nope"})
    assert bad.status_code == 400 and b"is not a point of the trend" in bad.content
    assert eng.post(f"/protocols/{p.pk}/edit/", {"trend": trend.pk, **loop}).status_code == 302
    doc, figures, evidence = content.build(Protocol.objects.get(pk=p.pk))
    judged = doc["measured"]["judged"]
    step = judged["steps"][0]["verdicts"]["settling_time"]
    assert (step["status"], step["value"]) == ("pass", 4.0)  # in the band 240 s after the step
    assert judged["statement"] == "On the plant, 1 of 1 measured step pass every criterion."
    assert evidence["trend"] == trend.sha256
    assert any(caption.startswith("Measured step at") for caption, _ in figures)


def test_an_assessment_that_a_protocol_judges_is_kept(client, people, done):
    eng = _client(client, people.engineer)
    eng.post("/protocols/new/", {"assessment": done.pk})
    page = eng.post(f"/assessments/{done.pk}/delete/", follow=True)
    assert "An acceptance protocol judges this assessment" in page.content.decode()
    assert type(done).objects.filter(pk=done.pk).exists()
