"""Accounts like a real product: an invitation to a site is accepted by the person (nobody is
added without consent), the members page answers the same for known and unknown names, a new
user chooses their password, a generated first password is changed at the first login, and a
production secret key shorter than 50 characters refuses to start."""

from __future__ import annotations

import re
from datetime import timedelta

import pytest
from django.contrib.auth import get_user_model
from django.test import Client
from django.utils import timezone

from tests.webapp.test_production import django, random_key
from webapp.sites.models import FirstPassword, Invitation, Membership

pytestmark = pytest.mark.django_db


def client_of(user) -> Client:
    c = Client()
    c.force_login(user)
    return c


def invite(people, username: str, role: str = "viewer") -> str:
    """The reply of the members page to an invitation of ``username``."""
    page = client_of(people.engineer).post(
        f"/sites/{people.site_a.pk}/members/",
        {"action": "invite", "username": username, "role": role},
        follow=True,
    )
    assert page.status_code == 200
    (reply,) = [str(m) for m in page.context["messages"]]
    return reply


def link_of(reply: str) -> str:
    return re.search(r"http://testserver(/sites/invitations/[^/ ]+/)", reply).group(1)


def test_an_existing_user_is_invited_not_added_and_accepts(people):
    reply = invite(people, people.outsider.username)
    assert not Membership.objects.filter(user=people.outsider, site=people.site_a).exists()
    c = client_of(people.outsider)
    sites = c.get("/sites/").content.decode()
    assert 'id="invitations"' in sites and "Site A as viewer" in sites
    r = c.post(link_of(reply), {"action": "accept"}, follow=True)
    assert "You joined Site A as viewer" in r.content.decode()
    assert Membership.objects.get(user=people.outsider, site=people.site_a).role == "viewer"
    assert not Invitation.objects.exists()


def test_a_declined_invitation_adds_nobody(people):
    reply = invite(people, people.outsider.username)
    client_of(people.outsider).post(link_of(reply), {"action": "decline"})
    assert not Membership.objects.filter(user=people.outsider, site=people.site_a).exists()
    assert not Invitation.objects.exists()


def test_the_reply_is_the_same_for_known_and_unknown_names(people):
    known = invite(people, people.outsider.username)
    unknown = invite(people, "nobody-of-that-name")

    def shape(reply: str, name: str) -> str:
        return re.sub(r"/sites/invitations/[^/ ]+/", "/LINK/", reply).replace(name, "NAME")

    assert shape(known, people.outsider.username) == shape(unknown, "nobody-of-that-name")
    assert not get_user_model().objects.filter(username="nobody-of-that-name").exists()


def test_a_new_user_chooses_a_password_on_the_link_and_joins(people):
    reply = invite(people, "newbie", role="engineer")
    anonymous = Client()
    form = anonymous.get(link_of(reply))
    assert 'id="new-account"' in form.content.decode()
    bad = anonymous.post(link_of(reply), {"new_password1": "x", "new_password2": "x"})
    assert bad.status_code == 200 and not get_user_model().objects.filter(username="newbie")
    good = "a-long passphrase 7391"
    r = anonymous.post(link_of(reply), {"new_password1": good, "new_password2": good})
    assert r.status_code == 302
    newbie = get_user_model().objects.get(username="newbie")
    assert newbie.check_password(good)
    assert Membership.objects.get(user=newbie, site=people.site_a).role == "engineer"
    assert anonymous.get("/sites/").status_code == 200  # logged in as newbie


def test_the_link_of_an_existing_name_asks_to_log_in_and_another_user_cannot_take_it(people):
    reply = invite(people, people.outsider.username)
    r = Client().get(link_of(reply))
    assert r.status_code == 302 and r["Location"].startswith("/login/")
    client_of(people.viewer).post(link_of(reply), {"action": "accept"})
    assert not Membership.objects.filter(user=people.outsider, site=people.site_a).exists()
    assert Invitation.objects.count() == 1


def test_an_expired_invitation_is_gone(people):
    reply = invite(people, people.outsider.username)
    old = timezone.now() - timedelta(days=Invitation.VALID_DAYS + 1)
    Invitation.objects.update(created_at=old)
    assert client_of(people.outsider).get(link_of(reply)).status_code == 404


def test_a_generated_first_password_is_changed_at_the_first_login(db, settings, tmp_path):
    from django.core.management import call_command

    settings.VAR_DIR = tmp_path
    settings.ADMIN_PASSWORD = None
    call_command("bootstrap", "--username", "first", "--no-examples", stdout=open("/dev/null", "w"))
    first = get_user_model().objects.get(username="first")
    password = (tmp_path / "first-login.txt").read_text().split("\n")[1]
    assert FirstPassword.objects.filter(user=first).exists()
    c = Client()
    assert c.post("/login/", {"username": "first", "password": password}).status_code == 302
    r = c.get("/")
    assert r.status_code == 302 and r["Location"] == "/password/"
    assert c.get("/sites/")["Location"] == "/password/"
    new = "my own passphrase 4417"
    r = c.post(
        "/password/",
        {"old_password": password, "new_password1": new, "new_password2": new},
    )
    assert r.status_code == 302
    assert not FirstPassword.objects.filter(user=first).exists()
    assert c.get("/sites/").status_code == 200


def test_a_first_password_the_operator_chose_is_kept(db, settings, tmp_path):
    from django.core.management import call_command

    settings.VAR_DIR = tmp_path
    settings.ADMIN_PASSWORD = "chosen-by-the-operator-123"
    call_command("bootstrap", "--username", "first", "--no-examples", stdout=open("/dev/null", "w"))
    assert not FirstPassword.objects.exists()


def test_a_short_production_key_refuses_to_start(tmp_path):
    run = django(tmp_path, "manage.py", "check", LOOPCHECK_HTTPS="1", LOOPCHECK_SECRET_KEY="short")
    assert run.returncode != 0
    assert (
        "LOOPCHECK_SECRET_KEY has 5 characters; LOOPCHECK_HTTPS=1 needs at least 50" in run.stderr
    )
    ok = django(
        tmp_path, "manage.py", "check", LOOPCHECK_HTTPS="1", LOOPCHECK_SECRET_KEY=random_key()
    )
    assert ok.returncode == 0, ok.stderr


def test_a_user_that_staff_add_changes_the_given_password_first(people):
    staff = get_user_model().objects.create_superuser("root", password="root-pass-8812")
    c = client_of(staff)
    r = c.post(
        "/admin/auth/user/add/",
        {
            "username": "given",
            "password1": "given-by-staff-5521",
            "password2": "given-by-staff-5521",
            "usable_password": "true",
        },
    )
    assert r.status_code == 302, r.content.decode()[:2000]
    given = get_user_model().objects.get(username="given")
    assert FirstPassword.objects.filter(user=given).exists()
    assert client_of(given).get("/")["Location"] == "/password/"
