"""plotly.js as the pages load it: the partial bundle, linked with its hash, cached for good."""

from __future__ import annotations

import re

import pytest
from django.test import Client

from tests.webapp.harness import make_done_assessment
from webapp.assessments.templatetags.loopcheck import PLOTLY_BUNDLE, plotly_source


def test_the_bundle_is_served_with_a_long_lived_cache_header(people):
    if plotly_source()[0] != PLOTLY_BUNDLE:
        pytest.fail("the partial plotly.js bundle is not built: make plotly")
    a = make_done_assessment(people.site_a, people.engineer)
    c = Client()
    c.force_login(people.viewer)
    page = c.get(f"/assessments/{a.pk}/").content.decode()
    src = re.search(r'<script src="(/static/build/plotly-loopcheck\.min\.js\?v=\w+)"', page)
    assert src, "the results page links the partial bundle with its hash"
    response = c.get(src.group(1))
    assert response.status_code == 200
    assert "immutable" in response["Cache-Control"]
    assert "max-age=315360000" in response["Cache-Control"]
