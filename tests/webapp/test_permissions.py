"""Nobody sees or changes anything of a site they do not belong to; viewers only read.

Every page and every API endpoint is tried as the engineer and the viewer of site A, as an
engineer of site B only (the outsider) and anonymously; lists are checked for what they hold.
"""

from __future__ import annotations

import json

import pytest
from django.urls import reverse
from rest_framework.authtoken.models import Token
from rest_framework.test import APIClient

from tests.webapp.harness import fmu_bytes, fopdt_config, make_done_assessment, make_system_model
from webapp.assessments.models import Assessment, Status, SystemModel


@pytest.fixture
def world(people):
    w = people
    w.a = make_done_assessment(w.site_a, w.engineer, name="A's assessment")
    w.a2 = make_done_assessment(w.site_a, w.engineer, name="A's second")
    w.b = make_done_assessment(w.site_b, w.outsider, name="B's assessment")
    w.model_a = make_system_model(w.site_a, w.engineer, name="A's FMU")
    w.model_b = make_system_model(w.site_b, w.outsider, name="B's FMU")
    return w


def client_for(user):
    from django.test import Client

    c = Client()
    if user is not None:
        c.force_login(user)
    return c


def api_for(user):
    c = APIClient()
    if user is not None:
        token, _ = Token.objects.get_or_create(user=user)
        c.credentials(HTTP_AUTHORIZATION=f"Token {token.key}")
    return c


def read_pages(w) -> list[str]:
    a, m = w.a.pk, w.model_a.pk
    return [
        reverse("assessment", args=[a]),
        reverse("assessment-report", args=[a]),
        reverse("assessment-report-download", args=[a]),
        reverse("assessment-csv", args=[a]),
        reverse("assessment-results-json", args=[a]),
        reverse("scenario-figure", args=[a, 0]),
        reverse("scenario-timeseries-csv", args=[a, 0]),
        reverse("system-model", args=[m]),
        reverse("compare") + f"?a={a}&b={w.a2.pk}",
    ]


def edit_pages(w) -> list[str]:
    a, s = w.a.pk, w.site_a.pk
    return [
        reverse("assessment-edit", args=[a]),
        reverse("assessment-json", args=[a]),
        reverse("assessment-new") + f"?site={s}",
        reverse("assessment-new-json") + f"?site={s}",
        reverse("system-model-upload") + f"?site={s}",
    ]


ACTIONS = ["start", "resume", "cancel", "clone", "delete"]


# --------------------------------------------------------------------------- pages


def test_engineer_reads_and_edits_every_page(world):
    c = client_for(world.engineer)
    for url in read_pages(world) + edit_pages(world):
        assert c.get(url).status_code == 200, url


def test_viewer_reads_but_cannot_open_edit_pages(world):
    c = client_for(world.viewer)
    for url in read_pages(world):
        assert c.get(url).status_code == 200, url
    for url in edit_pages(world):
        assert c.get(url).status_code == 403, url


def test_outsider_gets_404_for_every_page_of_another_site(world):
    c = client_for(world.outsider)
    for url in read_pages(world) + edit_pages(world):
        assert c.get(url).status_code == 404, url
    # Comparing one's own assessment with another site's is refused too.
    assert c.get(reverse("compare") + f"?a={world.b.pk}&b={world.a.pk}").status_code == 404


def test_anonymous_is_sent_to_login(world):
    c = client_for(None)
    for url in read_pages(world) + edit_pages(world) + [reverse("dashboard"), reverse("progress")]:
        response = c.get(url)
        assert response.status_code == 302 and response["Location"].startswith(reverse("login")), (
            url
        )


@pytest.mark.parametrize("action", ACTIONS)
def test_viewer_and_outsider_cannot_act(world, action):
    url = reverse("assessment-action", args=[world.a.pk, action])
    assert client_for(world.viewer).post(url).status_code == 403
    assert client_for(world.outsider).post(url).status_code == 404
    assert client_for(None).post(url).status_code == 302
    world.a.refresh_from_db()
    assert world.a.status == Status.DONE
    assert Assessment.objects.filter(site=world.site_a).count() == 2


def test_viewer_cannot_post_forms(world):
    c = client_for(world.viewer)
    s = world.site_a.pk
    config = json.dumps(fopdt_config(2))
    assert c.post(reverse("assessment-new-json"), {"site": s, "config": config}).status_code == 403
    assert (
        c.post(reverse("assessment-json", args=[world.a.pk]), {"config": config}).status_code == 403
    )
    upload = c.post(reverse("system-model-upload"), {"site": s, "name": "x"})
    assert upload.status_code == 403
    assert Assessment.objects.filter(site=world.site_a).count() == 2
    assert SystemModel.objects.filter(site=world.site_a).count() == 1


def test_outsider_cannot_post_into_another_site(world):
    c = client_for(world.outsider)
    config = json.dumps(fopdt_config(2))
    assert (
        c.post(
            reverse("assessment-new-json"), {"site": world.site_a.pk, "config": config}
        ).status_code
        == 404
    )
    assert Assessment.objects.filter(site=world.site_a).count() == 2


def test_engineer_actions_work(world, django_capture_on_commit_callbacks):
    c = client_for(world.engineer)
    response = c.post(reverse("assessment-action", args=[world.a.pk, "clone"]))
    assert response.status_code == 302
    clone = Assessment.objects.get(cloned_from=world.a)
    assert clone.status == Status.DRAFT and clone.config == world.a.config
    with django_capture_on_commit_callbacks(execute=False) as callbacks:
        assert c.post(reverse("assessment-action", args=[clone.pk, "start"])).status_code == 302
    clone.refresh_from_db()
    assert clone.status == Status.QUEUED and len(callbacks) == 1
    assert c.post(reverse("assessment-action", args=[clone.pk, "cancel"])).status_code == 302
    clone.refresh_from_db()
    assert clone.status == Status.CANCELLED
    assert c.post(reverse("assessment-action", args=[clone.pk, "delete"])).status_code == 302
    assert not Assessment.objects.filter(pk=clone.pk).exists()


def test_dashboard_and_progress_list_only_own_sites(world):
    page = client_for(world.viewer).get(reverse("dashboard")).content.decode()
    assert "A&#x27;s assessment" in page and "A&#x27;s FMU" in page
    assert "B&#x27;s assessment" not in page and "B&#x27;s FMU" not in page
    ids = f"{world.a.pk},{world.b.pk}"
    body = client_for(world.outsider).get(reverse("progress") + f"?ids={ids}").json()
    assert [p["id"] for p in body["assessments"]] == [world.b.pk]


def test_compare_choices_hold_only_own_sites(world):
    page = client_for(world.outsider).get(reverse("compare")).content.decode()
    assert "B&#x27;s assessment" in page and "A&#x27;s" not in page


def test_new_form_offers_only_own_site_models(world):
    page = (
        client_for(world.engineer)
        .get(reverse("assessment-new") + f"?site={world.site_a.pk}")
        .content.decode()
    )
    assert f"model:{world.model_a.pk}" in page and f"model:{world.model_b.pk}" not in page
    # Naming another site's model by its key does not reach it.
    other = (
        client_for(world.engineer)
        .get(reverse("assessment-new") + f"?site={world.site_a.pk}&system=model:{world.model_b.pk}")
        .content.decode()
    )
    assert 'id="config-form"' not in other


# --------------------------------------------------------------------------- API


def api_reads(w) -> list[str]:
    a, m = w.a.pk, w.model_a.pk
    base = f"/api/assessments/{a}"
    return [
        f"{base}/",
        f"{base}/results/",
        f"{base}/kpis/",
        f"{base}/kpis/?format=csv",
        f"{base}/scenarios/",
        f"{base}/scenarios/0/",
        f"{base}/scenarios/0/timeseries/",
        f"{base}/scenarios/0/timeseries/?format=csv",
        f"/api/system-models/{m}/",
        f"/api/sites/{w.site_a.pk}/",
    ]


def test_api_engineer_and_viewer_read_everything_of_their_site(world):
    for user in (world.engineer, world.viewer):
        api = api_for(user)
        for url in api_reads(world):
            assert api.get(url).status_code == 200, (user.username, url)


def test_api_outsider_gets_404_and_anonymous_401(world):
    for url in api_reads(world):
        assert api_for(world.outsider).get(url).status_code == 404, url
        assert api_for(None).get(url).status_code == 401, url


def test_api_lists_hold_only_own_sites(world):
    api = api_for(world.outsider)
    names = [a["name"] for a in api.get("/api/assessments/").json()["results"]]
    assert names == ["B's assessment"]
    models_ = [m["name"] for m in api.get("/api/system-models/").json()["results"]]
    assert models_ == ["B's FMU"]
    sites = [s["name"] for s in api.get("/api/sites/").json()["results"]]
    assert sites == ["Site B"]
    # Filtering by another site's id finds nothing rather than leaking.
    assert api.get(f"/api/assessments/?site={world.site_a.pk}").json()["count"] == 0
    viewer = api_for(world.viewer).get("/api/assessments/").json()
    assert sorted(a["name"] for a in viewer["results"]) == ["A's assessment", "A's second"]


def test_api_viewer_cannot_write(world):
    api = api_for(world.viewer)
    base = f"/api/assessments/{world.a.pk}"
    for url in (f"{base}/start/", f"{base}/cancel/", f"{base}/clone/"):
        assert api.post(url).status_code == 403, url
    assert api.patch(f"{base}/", {"config": fopdt_config(3)}, format="json").status_code == 403
    assert api.delete(f"{base}/").status_code == 403
    created = api.post(
        "/api/assessments/", {"site": world.site_a.pk, "config": fopdt_config(2)}, format="json"
    )
    assert created.status_code == 403
    upload = api.post(
        "/api/system-models/",
        {"site": world.site_a.pk, "file": _upload_file()},
        format="multipart",
    )
    assert upload.status_code == 403
    assert api.delete(f"/api/system-models/{world.model_a.pk}/").status_code == 403
    assert Assessment.objects.filter(site=world.site_a).count() == 2
    assert SystemModel.objects.filter(site=world.site_a).count() == 1


def test_api_outsider_cannot_write_into_another_site(world):
    api = api_for(world.outsider)
    base = f"/api/assessments/{world.a.pk}"
    for url in (f"{base}/start/", f"{base}/cancel/", f"{base}/clone/"):
        assert api.post(url).status_code == 404, url
    assert api.delete(f"{base}/").status_code == 404
    assert api.delete(f"/api/system-models/{world.model_a.pk}/").status_code == 404
    created = api.post(
        "/api/assessments/", {"site": world.site_a.pk, "config": fopdt_config(2)}, format="json"
    )
    assert created.status_code == 400 and "site" in created.json()
    # Another site's system model cannot be named in one's own assessment either.
    borrowed = api.post(
        "/api/assessments/",
        {"site": world.site_b.pk, "system_model": world.model_a.pk, "config": fopdt_config(2)},
        format="json",
    )
    assert borrowed.status_code == 400 and "system_model" in borrowed.json()
    upload = api.post(
        "/api/system-models/", {"site": world.site_a.pk, "file": _upload_file()}, format="multipart"
    )
    assert upload.status_code == 400
    assert Assessment.objects.filter(site=world.site_a).count() == 2
    assert SystemModel.objects.filter(site=world.site_a).count() == 1


def test_api_engineer_writes(world, django_capture_on_commit_callbacks):
    api = api_for(world.engineer)
    with django_capture_on_commit_callbacks(execute=False) as callbacks:
        created = api.post(
            "/api/assessments/",
            {"site": world.site_a.pk, "config": fopdt_config(2), "start": True},
            format="json",
        )
    assert created.status_code == 201, created.json()
    a = Assessment.objects.get(pk=created.json()["id"])
    assert a.status == Status.QUEUED and len(callbacks) == 1
    assert api.post(f"/api/assessments/{a.pk}/cancel/").json()["status"] == "cancelled"
    assert api.post(f"/api/assessments/{a.pk}/cancel/").status_code == 409
    assert api.post(f"/api/assessments/{a.pk}/clone/").status_code == 201
    upload = api.post(
        "/api/system-models/", {"site": world.site_a.pk, "file": _upload_file()}, format="multipart"
    )
    assert upload.status_code == 201, upload.json()
    assert [v["name"] for v in upload.json()["outputs"]] == ["y"]


def test_token_endpoint_gives_a_token_that_acts_as_the_user(world):
    response = APIClient().post("/api/token/", {"username": "view", "password": "pw-view-123"})
    token = response.json()["token"]
    api = APIClient()
    api.credentials(HTTP_AUTHORIZATION=f"Token {token}")
    assert api.get(f"/api/assessments/{world.a.pk}/").status_code == 200
    assert api.post(f"/api/assessments/{world.a.pk}/start/").status_code == 403


def _upload_file():
    from django.core.files.uploadedfile import SimpleUploadedFile

    return SimpleUploadedFile("fopdt.fmu", fmu_bytes(), content_type="application/octet-stream")
