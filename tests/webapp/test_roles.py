"""What each role sees and may do: menus, styled error pages, site members, the Django admin."""

from __future__ import annotations

import re

import pytest
from django.contrib.auth import get_user_model
from django.test import Client

from tests.webapp.harness import make_done_assessment
from webapp.sites.models import Invitation, Membership, Role


def client_of(user) -> Client:
    c = Client()
    c.force_login(user)
    return c


def nav(page: str) -> str:
    return re.search(r'<nav aria-label="main">(.*?)</nav>', page, re.S).group(1)


def test_a_viewer_gets_no_new_assessment_link_but_their_sites(people):
    # Sites lists one's sites and the invitations that wait there for everyone.
    menu = nav(client_of(people.viewer).get("/").content.decode())
    assert "New assessment" not in menu and "Compare" in menu
    assert 'href="/sites/">Sites' in menu


def test_an_engineer_gets_them(people):
    menu = nav(client_of(people.engineer).get("/").content.decode())
    assert "New assessment" in menu and 'href="/sites/">Sites' in menu and "Admin" not in menu


def test_staff_get_the_admin_link_and_the_django_admin(people):
    people.engineer.is_staff = people.engineer.is_superuser = True
    people.engineer.save()
    c = client_of(people.engineer)
    assert "Admin" in nav(c.get("/").content.decode())
    assert c.get("/admin/").status_code == 200
    assert c.get("/admin/sites/site/").status_code == 200
    assert c.get("/admin/assessments/assessment/").status_code == 200


@pytest.mark.parametrize(
    "who, url, code, words",
    [
        ("viewer", "/assessments/new/?site={site}", 403, "Not allowed"),
        ("viewer", "/assessments/new/", 403, "only engineers of a site create assessments"),
        ("outsider", "/assessments/{pk}/", 404, "Not found"),
        ("viewer", "/no/such/page/", 404, "Not found"),
    ],
)
def test_error_pages_are_styled_pages_with_the_menu(people, settings, who, url, code, words):
    settings.DEBUG = False
    a = make_done_assessment(people.site_a, people.engineer)
    response = client_of(getattr(people, who)).get(url.format(pk=a.pk, site=people.site_a.pk))
    page = response.content.decode()
    assert response.status_code == code
    assert 'id="error-page"' in page and words in page
    assert "style.css" in page and 'class="skip-link"' in page


def test_the_500_page_stands_alone(people):
    from django.template.loader import render_to_string

    page = render_to_string("500.html")
    assert "Something went wrong" in page and "style.css" in page


def test_favicon_is_served(people):
    response = client_of(people.viewer).get("/favicon.ico", follow=True)
    assert response.status_code == 200
    assert b"<svg" in b"".join(response.streaming_content)


def test_an_engineer_invites_changes_a_role_and_removes(people):
    c = client_of(people.engineer)
    url = f"/sites/{people.site_a.pk}/members/"
    page = c.post(url, {"action": "invite", "username": "newbie", "role": "viewer"}, follow=True)
    assert "newbie is invited to Site A as viewer" in page.content.decode()
    newbie = get_user_model().objects.create_user("newbie", password="x-long-pass-991")
    invitation = Invitation.objects.get(username="newbie")
    client_of(newbie).post(f"/sites/invitations/{invitation.token}/", {"action": "accept"})
    member = Membership.objects.get(user=newbie, site=people.site_a)
    c.post(url, {"action": "role", "membership": member.pk, "role": "engineer"})
    member.refresh_from_db()
    assert member.role == Role.ENGINEER
    c.post(url, {"action": "remove", "membership": member.pk})
    assert not Membership.objects.filter(pk=member.pk).exists()


def test_a_site_keeps_its_last_engineer(people):
    c = client_of(people.engineer)
    me = Membership.objects.get(user=people.engineer, site=people.site_a)
    url = f"/sites/{people.site_a.pk}/members/"
    page = c.post(url, {"action": "role", "membership": me.pk, "role": "viewer"}, follow=True)
    assert "keeps at least one engineer" in page.content.decode()
    me.refresh_from_db()
    assert me.role == Role.ENGINEER


def test_viewers_and_outsiders_cannot_manage_members(people):
    url = f"/sites/{people.site_a.pk}/members/"
    assert client_of(people.viewer).get(url).status_code == 403
    assert client_of(people.outsider).get(url).status_code == 404


def test_the_first_user_of_an_installation_can_open_the_django_admin(db, settings, tmp_path):
    from django.core.management import call_command

    settings.VAR_DIR = tmp_path
    settings.ADMIN_PASSWORD = "chosen-by-the-operator-123"  # a generated one is changed first
    call_command("bootstrap", "--username", "first", "--no-examples", stdout=open("/dev/null", "w"))
    first = get_user_model().objects.get(username="first")
    response = client_of(first).get("/admin/sites/membership/")
    assert response.status_code == 200 and "first at Demo building" in response.content.decode()
