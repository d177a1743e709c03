"""A config from the API or a page names no server file: a measured series is an upload of the
site, named by id; paths to server files (and to another site's uploads) are refused with 400
at their field, without a word of the file's content."""

from __future__ import annotations

import os

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.test import Client
from rest_framework.authtoken.models import Token
from rest_framework.test import APIClient

from tests.webapp.harness import fopdt_config, make_system_model
from webapp.assessments.models import Assessment, SeriesFile
from webapp.assessments.series import store_series
from webapp.assessments.sources import engine_config_of

TREND = "time,d_meas,other\n0,0.5,1\n400,-1.0,1\n900,1.5,1\n"


def api_for(user) -> APIClient:
    token, _ = Token.objects.get_or_create(user=user)
    api = APIClient()
    api.credentials(HTTP_AUTHORIZATION=f"Token {token.key}")
    return api


def upload(site, user, text: str = TREND, name: str = "trend.csv") -> SeriesFile:
    return store_series(site, "", SimpleUploadedFile(name, text.encode()), user)


def csv_config(**csv) -> dict:
    config = fopdt_config(2)
    config["doe"]["disturbances"] = [
        {"variable": "d", "function": "csv", "column": "d_meas", **csv}
    ]
    return config


def post(api, site, config, **extra):
    return api.post(
        "/api/assessments/", {"site": site.pk, "config": config, **extra}, format="json"
    )


def pointers(response) -> list[str]:
    return [issue["pointer"] for issue in response.json()["config"]]


def file_words(path: str) -> set[str]:
    """Distinct words of a file (up to 64 kB), to show that none comes back in an answer."""
    with open(path, "rb") as fh:
        text = fh.read(65536).decode(errors="replace")
    for sep in "\0:=,/":
        text = text.replace(sep, "\n")
    return {w for w in text.split() if len(w) >= 4}


# --------------------------------------------------------------------------- refused paths


@pytest.mark.parametrize("path", ["/etc/passwd", "/proc/self/environ", "/dev/zero"])
def test_a_server_file_as_a_series_is_refused_at_its_field(people, path):
    response = post(api_for(people.engineer), people.site_a, csv_config(file=path))
    assert response.status_code == 400
    assert pointers(response) == ["/doe/disturbances/0/file"]
    body = response.content.decode()
    assert not [w for w in file_words(path) if w in body]
    assert not Assessment.objects.exists()


def test_a_setpoint_series_path_is_refused_at_the_setpoint(people):
    config = fopdt_config(2)
    config["doe"]["setpoint"] = {"function": "csv", "file": "/etc/passwd", "column": "x"}
    response = post(api_for(people.engineer), people.site_a, config)
    assert response.status_code == 400 and pointers(response) == ["/doe/setpoint/file"]


def test_a_path_into_another_sites_media_is_refused(people):
    theirs = upload(people.site_b, people.outsider)
    assert os.path.isfile(theirs.file.path)
    response = post(api_for(people.engineer), people.site_a, csv_config(file=theirs.file.path))
    assert response.status_code == 400 and pointers(response) == ["/doe/disturbances/0/file"]


def test_another_sites_series_id_looks_as_if_it_did_not_exist(people):
    theirs = upload(people.site_b, people.outsider)
    response = post(api_for(people.engineer), people.site_a, csv_config(series=theirs.pk))
    assert response.status_code == 400
    assert pointers(response) == ["/doe/disturbances/0/series"]
    assert response.json()["config"][0]["message"] == f"no uploaded series {theirs.pk} at this site"


def test_another_sites_fmu_path_is_refused_even_beside_an_own_system_model(people):
    theirs = make_system_model(people.site_b, people.outsider)
    ours = make_system_model(people.site_a, people.engineer)
    config = fopdt_config(2)
    config["system"] = {"fmu": theirs.file.path, "y": "y", "u": "u"}
    api = api_for(people.engineer)
    for extra in ({}, {"system_model": ours.pk}):
        response = post(api, people.site_a, config, **extra)
        assert response.status_code == 400 and pointers(response) == ["/system/fmu"]


def test_a_controller_fmu_path_is_refused_and_a_bundled_controller_accepted(people):
    theirs = make_system_model(people.site_b, people.outsider)
    config = fopdt_config(2)
    config["controller"] = {"type": "fmu", "fmu": theirs.file.path, "u": "u", "r": "r", "y": "y"}
    api = api_for(people.engineer)
    response = post(api, people.site_a, config)
    assert response.status_code == 400 and pointers(response) == ["/controller/fmu"]
    config["controller"]["fmu"] = "pid"
    assert post(api, people.site_a, config).status_code == 201


def test_the_json_editor_refuses_a_path_at_its_field(people):
    c = Client()
    c.force_login(people.engineer)
    text = __import__("json").dumps(csv_config(file="/etc/passwd"))
    page = c.post(f"/assessments/new/json/?site={people.site_a.pk}", {"config": text})
    assert page.status_code == 200
    body = page.content.decode()
    assert "/doe/disturbances/0/file" in body and "names no file" in body
    assert "root:x:0:0" not in body
    assert not Assessment.objects.exists()


def test_a_stored_config_that_names_a_path_does_not_run(people):
    a = Assessment.objects.create(
        site=people.site_a, name="old", config=csv_config(file="/etc/passwd")
    )
    from assessment.errors import ConfigError

    with pytest.raises(ConfigError) as caught:
        engine_config_of(a)
    assert [i.pointer for i in caught.value.issues] == ["/doe/disturbances/0/file"]


# --------------------------------------------------------------------------- uploads


def test_an_uploaded_series_is_accepted_by_id_and_its_path_filled_in_to_run(people):
    series = upload(people.site_a, people.engineer)
    response = post(api_for(people.engineer), people.site_a, csv_config(series=series.pk))
    assert response.status_code == 201, response.json()
    a = Assessment.objects.get(pk=response.json()["id"])
    assert "file" not in a.config["doe"]["disturbances"][0]
    spec = engine_config_of(a)["doe"]["disturbances"][0]
    # This host's copy of the stored bytes (any worker host fetches them from the database).
    assert spec["series"] == series.pk
    with series.file.open("rb") as fh:
        assert open(spec["file"], "rb").read() == fh.read()


def test_the_series_api_stores_a_checked_upload_named_by_content_hash(people):
    api = api_for(people.engineer)
    response = api.post(
        "/api/series/",
        {"site": people.site_a.pk, "file": SimpleUploadedFile("../../etc/x.csv", TREND.encode())},
        format="multipart",
    )
    assert response.status_code == 201, response.json()
    data = response.json()
    assert data["columns"] == ["time", "d_meas", "other"] and data["n_rows"] == 3
    assert data["original_filename"] == "x.csv" and data["name"] == "x.csv"
    stored = SeriesFile.objects.get(pk=data["id"])
    # Named by site and content hash (a suffix when the same content is stored twice).
    assert stored.file.name.startswith(f"series/site-{people.site_a.pk}/{stored.sha256}")
    assert stored.file.name.endswith(".csv")
    assert api.get("/api/series/").json()["results"][0]["id"] == data["id"]


@pytest.mark.parametrize(
    "text, words",
    [
        ("", "empty"),
        ("time,x\n", "no rows"),
        (b"\xff\xfe", "not UTF-8"),
        ("a,a\n1,2\n", "repeated"),
    ],
    ids=["empty", "header only", "binary", "repeated column"],
)
def test_the_series_api_refuses_what_cannot_be_a_series(people, text, words):
    data = text if isinstance(text, bytes) else text.encode()
    response = api_for(people.engineer).post(
        "/api/series/",
        {"site": people.site_a.pk, "file": SimpleUploadedFile("s.csv", data)},
        format="multipart",
    )
    assert response.status_code == 400 and words in response.json()["file"][0]
    assert not SeriesFile.objects.exists()


def test_a_series_above_the_upload_limit_is_refused(people, settings):
    settings.MAX_SERIES_BYTES = 32
    response = api_for(people.engineer).post(
        "/api/series/",
        {"site": people.site_a.pk, "file": SimpleUploadedFile("s.csv", TREND.encode())},
        format="multipart",
    )
    assert response.status_code == 400 and "upload limit" in response.json()["file"][0]


def test_viewers_and_outsiders_cannot_upload_or_see_a_series(people):
    mine = upload(people.site_a, people.engineer)
    body = {"site": people.site_a.pk, "file": SimpleUploadedFile("s.csv", TREND.encode())}
    assert api_for(people.viewer).post("/api/series/", body, format="multipart").status_code == 403
    outsider = api_for(people.outsider)
    assert outsider.get(f"/api/series/{mine.pk}/").status_code == 404
    assert outsider.get("/api/series/").json()["results"] == []


def test_a_series_that_an_assessment_names_is_not_deleted(people):
    series = upload(people.site_a, people.engineer)
    api = api_for(people.engineer)
    assert post(api, people.site_a, csv_config(series=series.pk)).status_code == 201
    assert api.delete(f"/api/series/{series.pk}/").status_code == 400
    Assessment.objects.all().delete()
    assert api.delete(f"/api/series/{series.pk}/").status_code == 204


def test_the_upload_page_stores_a_series_and_shows_its_columns_and_id(people):
    c = Client()
    c.force_login(people.engineer)
    response = c.post(
        "/series/upload/",
        {
            "site": people.site_a.pk,
            "name": "Trend",
            "file": SimpleUploadedFile("t.csv", TREND.encode()),
        },
    )
    assert response.status_code == 302
    series = SeriesFile.objects.get(site=people.site_a)
    page = c.get(response["Location"]).content.decode()
    assert "d_meas" in page and f"&quot;series&quot;: {series.pk}" in page


# --------------------------------------------------------------------------- what results show


def test_results_and_report_name_uploads_without_the_servers_paths(people, settings):
    from tests.webapp.harness import make_done_assessment

    model = make_system_model(people.site_a, people.engineer)
    series = upload(people.site_a, people.engineer)
    a = make_done_assessment(people.site_a, people.engineer)
    resolved = dict(a.resolved_config)
    resolved["system"] = {**resolved["system"], "fmu": model.file.path}
    spec = {"variable": "d", "function": "csv", "series": series.pk, "file": series.file.path}
    resolved["doe"] = {**resolved["doe"], "disturbances": [{**spec, "column": "d_meas"}]}
    Assessment.objects.filter(pk=a.pk).update(system_model=model, resolved_config=resolved)
    api = api_for(people.engineer)
    body = api.get(f"/api/assessments/{a.pk}/results/").content.decode()
    assert str(settings.MEDIA_ROOT) not in body
    config = api.get(f"/api/assessments/{a.pk}/results/").json()["config"]
    assert config["system"]["fmu"] == model.original_filename
    assert "file" not in config["doe"]["disturbances"][0]
    c = Client()
    c.force_login(people.engineer)
    report = c.get(f"/assessments/{a.pk}/report.html").content.decode()
    assert str(settings.MEDIA_ROOT) not in report and model.original_filename in report


def test_a_csv_download_writes_no_formula_a_spreadsheet_would_run():
    from webapp.assessments.results import to_csv

    text = to_csv(["index", "=HYPERLINK(1)"], [[1, -1.5, "-2.5", "@SUM(A1)", "+1+1", "ok", None]])
    header, row = text.splitlines()
    assert header == "index,'=HYPERLINK(1)"
    assert row == "1,-1.5,-2.5,'@SUM(A1),'+1+1,ok,"
