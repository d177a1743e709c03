"""Template filters and tags: numbers and percentages for people, the plotly.js script."""

import hashlib
import json
from functools import lru_cache
from pathlib import Path

from django import template
from django.conf import settings
from django.contrib.staticfiles import finders
from django.templatetags.static import static
from django.utils.html import format_html
from django.utils.safestring import mark_safe

from assessment.advice.outcome import ORDER
from assessment.report.plots import PLOTLY_CONFIG
from webapp.assessments.figures import script_safe
from webapp.assessments.wording import num as _num
from webapp.assessments.wording import percent as _percent
from webapp.sites import access
from webapp.sites.models import Role

register = template.Library()


@register.filter
def num(value, digits=3):
    """Three significant digits (or ``digits``); '—' for none."""
    return _num(value, int(digits))


@register.filter
def pct(fraction):
    """A fraction as a whole percentage."""
    return _percent(fraction)


@register.filter
def sortval(value):
    """A value for the table's data-sort attribute (empty for none)."""
    return (
        ""
        if value is None
        else repr(float(value))
        if isinstance(value, int | float)
        else str(value)
    )


@register.filter
def get(mapping, key):
    return (mapping or {}).get(key)


@register.filter
def status_order(status):
    """A scenario status's place in the table's sort order (ok, infeasible, failed, missing)."""
    return ORDER.get(status, len(ORDER))


#: The partial plotly.js bundle (``make plotly``) and the Python package's full plotly.js.
PLOTLY_BUNDLE = "build/plotly-loopcheck.min.js"
PLOTLY_FULL = "plotly/plotly.min.js"


@lru_cache(maxsize=1)
def plotly_source() -> tuple[str, str]:
    """(static path, content hash) of the plotly.js the pages load: the partial bundle where it
    is built (unless LOOPCHECK_PLOTLY_FULL is set: the benchmark compares), else the full one.
    The hash in the URL lets browsers cache it for good."""
    names = (PLOTLY_FULL,) if settings.FULL_PLOTLY else (PLOTLY_BUNDLE,)
    for name in (*names, PLOTLY_FULL):
        path = finders.find(name)
        if path:
            digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]
            return name, digest
    return PLOTLY_FULL, ""


@register.simple_tag
def plotly_script(defer: bool = False) -> str:
    """The <script> tags of plotly.js and of its config (id "plotly-config"). ``defer``: the
    page is shown before plotly.js is evaluated (app.js draws the figures once it is)."""
    name, digest = plotly_source()
    url = static(name) + (f"?v={digest}" if digest else "")
    return format_html(
        '<script src="{}"{}></script>\n<script type="application/json" id="plotly-config">{}'
        "</script>",
        url,
        " defer" if defer else "",
        plotly_config(),
    )


@register.simple_tag
def plotly_config() -> str:
    """plotly.js's config of every figure, as JSON for a <script type="application/json">."""
    return mark_safe(script_safe(json.dumps(PLOTLY_CONFIG)))  # noqa: S308 - escaped for <script>


@register.filter
def is_engineer(user) -> bool:
    """True when ``user`` is an engineer of at least one site (may create and run)."""
    return access.sites_of(user, role=Role.ENGINEER).exists()
