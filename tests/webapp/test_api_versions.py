"""The API's versions: /api/v1/ serves every app's endpoints with no deprecation; the
unversioned /api/ paths answer the same with Deprecation and Link to their successor; each has
its own OpenAPI document (the aliases' operations marked deprecated); every URL module of the
API's map is under both."""

from __future__ import annotations

from django.test import Client
from django.urls import get_resolver
from rest_framework.authtoken.models import Token

from webapp.api import versions


def api(people) -> Client:
    return Client(HTTP_AUTHORIZATION=f"Token {Token.objects.create(user=people.viewer).key}")


def test_v1_answers_without_deprecation_and_the_alias_with_it(people):
    c = api(people)
    new, old = c.get("/api/v1/sites/"), c.get("/api/sites/?page=1")
    assert new.status_code == old.status_code == 200
    assert new.json() == old.json()
    assert "Deprecation" not in new and "Link" not in new
    assert old["Deprecation"] == f"@{int(versions.DEPRECATED_SINCE.timestamp())}"
    assert old["Link"] == (
        '</api/v1/sites/>; rel="successor-version", </api/v1/docs/>; rel="deprecation"'
    )
    # An error under an alias is deprecated too; a page outside the API is not.
    assert "Deprecation" in c.get("/api/assessments/999999/")
    assert "Deprecation" not in c.get("/loops/")


def test_each_version_has_its_own_document(people):
    c = api(people)
    v1 = c.get("/api/v1/schema/?format=json").json()["paths"]
    old = c.get("/api/schema/?format=json").json()["paths"]
    assert all(p.startswith("/api/v1/") for p in v1)
    assert not any(p.startswith("/api/v1/") for p in old)
    assert {p.replace("/api/v1/", "/api/") for p in v1} == set(old)
    assert old["/api/sites/"]["get"]["deprecated"] is True
    assert "deprecated" not in v1["/api/v1/sites/"]["get"]
    for path in (
        "/api/v1/loops/",
        "/api/v1/trends/",
        "/api/v1/live/{sid}/step/",
        "/api/v1/webhooks/",
    ):
        assert path in v1
    assert c.get("/api/v1/docs/").status_code == 200


def test_every_module_of_the_api_map_is_served_under_both():
    """What the lead's merge relies on: a module added to api/urls.py's map is under /api/v1/
    and /api/ alike, by URL namespace."""
    resolver = get_resolver()
    v1 = resolver.namespace_dict["v1"][1]
    old = resolver.namespace_dict["unversioned"][1]
    assert v1.urlconf_module.__name__ == old.urlconf_module.__name__ == "webapp.api.urls"
    assert resolver.resolve("/api/v1/loops/").namespaces == ["v1"]
    assert resolver.resolve("/api/loops/").namespaces == ["unversioned"]
