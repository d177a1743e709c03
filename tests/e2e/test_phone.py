"""Every page type fits a phone (375 px) in Debian's chromium: the page itself never scrolls
sideways; wide tables scroll inside their own box."""

from __future__ import annotations

import os

import pytest

from tests.e2e import test_pages
from tests.e2e.test_pages import open_as
from tests.webapp.harness import make_done_assessment, make_system_model

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")

browser = test_pages.browser  # the fixtures, by name
close_db = test_pages.close_db

WIDEST = """() => {
  const page = document.documentElement.scrollWidth;
  const out = [...document.querySelectorAll('main *')].filter(e => {
    const r = e.getBoundingClientRect();
    return r.width > 0 && r.right > window.innerWidth + 1 && !e.closest('.table-wrap, .table-scroll, table.list, .plot, pre');
  }).slice(0, 3).map(e => e.tagName + (e.id ? '#' + e.id : '') + '.' + e.className);
  return [page, out];
}"""


def _pages(a, b, model) -> list[str]:
    return [
        "/",
        "/assessments/new/",
        f"/assessments/{a.pk}/",
        f"/assessments/{a.pk}/edit/",
        f"/assessments/{a.pk}/json/",
        f"/assessments/{a.pk}/report/",
        f"/assessments/compare/?a={a.pk}&b={b.pk}",
        "/sites/",
        "/models/upload/",
        f"/models/{model.pk}/",
        "/series/upload/",
        "/measured/",
        "/measured/trends/upload/",
    ]


def test_every_page_type_fits_375_px(django_db_setup, live_server, people_tx, browser, close_db):
    a = make_done_assessment(people_tx.site_a, people_tx.engineer, name="before")
    b = make_done_assessment(people_tx.site_a, people_tx.engineer, name="after")
    model = make_system_model(people_tx.site_a, people_tx.engineer)
    page = open_as(browser, live_server, "eng", "pw-eng-123", width=375, height=800)
    pages = _pages(a, b, model) + [f"/sites/{people_tx.site_a.pk}/members/"]
    too_wide = {}
    for url in pages:
        response = page.goto(live_server.url + url)
        assert response.status < 400, (url, response.status)
        page.wait_for_load_state("load")
        width, culprits = page.evaluate(WIDEST)
        if width > 375:
            too_wide[url] = (width, culprits)
    assert too_wide == {}
