"""Every link of the nav and the dashboard leads to its page, for each role, in Debian's
chromium: no answer is a 404 or an error, and none is the REST framework's JSON."""

from __future__ import annotations

import os

import pytest

from tests.e2e import test_pages
from tests.e2e.test_pages import open_as
from tests.webapp.harness import make_done_assessment

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")

chromium = test_pages.chromium  # the fixtures, by name
browser = test_pages.browser
close_db = test_pages.close_db

LINKS = """() => [...document.querySelectorAll('header nav a[href], main a[href]')]
  .map(a => a.href.split('#')[0]).filter(h => h.startsWith(location.origin) && !h.includes('/logout'))"""


def _follow_every_link(page, base: str) -> dict[str, str]:
    """The links of the dashboard and its nav, each opened: {url: what was wrong} (empty when
    every one is an HTML page that answered below 400)."""
    page.goto(f"{base}/")
    wrong = {}
    for url in sorted(set(page.evaluate(LINKS))):
        response = page.goto(url)
        kind = response.headers.get("content-type", "")
        if response.status >= 400:
            wrong[url] = f"answered {response.status}"
        elif not kind.startswith("text/html"):
            wrong[url] = f"is {kind}, not a page"
    return wrong


@pytest.mark.parametrize(
    "username,password",
    [
        ("eng", "pw-eng-123"),
        ("view", "pw-view-123"),
        ("out", "pw-out-123"),
        ("boss", "pw-boss-123"),
    ],
)
def test_every_nav_and_dashboard_link_opens_its_page(
    django_db_setup, live_server, people_tx, browser, close_db, username, password
):
    from django.contrib.auth import get_user_model

    get_user_model().objects.create_superuser("boss", password="pw-boss-123")
    make_done_assessment(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, username, password)
    nav = page.locator("header nav a").all_inner_texts()
    assert "Sites" in nav and "Dashboard" in nav
    assert _follow_every_link(page, live_server.url) == {}


def test_the_sites_nav_link_is_the_page_of_ones_sites_not_the_api(
    django_db_setup, live_server, people_tx, browser, close_db
):
    page = open_as(browser, live_server, "view", "pw-view-123")
    page.click("header nav a:text-is('Sites')")
    page.wait_for_load_state()
    assert page.url == f"{live_server.url}/sites/"
    assert page.locator("#sites").inner_text().count("Site A") == 1
    page.goto(f"{live_server.url}/")
    page.click("main a:text-is('Site A')")
    page.wait_for_load_state()
    assert page.url.startswith(f"{live_server.url}/sites/")
