"""A figure spec of ``assessment.report.plots`` ({"data", "layout"}) as the JSON and the HTML plotly
writes for it, without building and validating plotly's figure objects (that costs more than
writing them), and plotly.js itself for a page that inlines it: the partial bundle of the
traces Loopcheck draws where ``make plotly`` built it (``PLOTLY_BUNDLE``, which the web pages
load too), else the plotly package's full plotly.js."""

from __future__ import annotations

import json
import pkgutil
from functools import lru_cache
from pathlib import Path
from typing import Any

from _plotly_utils.utils import convert_to_base64
from plotly.io import to_html
from plotly.io.json import to_json_plotly
from plotly.offline import get_plotlyjs

from assessment.report.plots import PLOTLY_CONFIG


@lru_cache(maxsize=1)
def _template(name: str = "plotly_white") -> dict:
    """A plotly template as the JSON plotly ships it (what ``go.Figure`` expands a template
    name into), read without building plotly's Template object."""
    return json.loads(pkgutil.get_data("plotly", f"package_data/templates/{name}.json"))


def figure_json(spec: dict) -> dict:
    """The JSON of a figure spec as ``go.Figure(spec).to_dict()`` gives it, without validating:
    the template name expanded, numpy arrays as plotly.js typed arrays (base64)."""
    figure = _copy(spec)  # the conversion replaces arrays in place: leave ``spec`` alone
    template = figure["layout"].pop("template", None)
    if isinstance(template, str):
        template = _copy(_template(template))  # the cached one stays as plotly ships it
    if template is not None:  # plotly puts it first
        figure["layout"] = {"template": template, **figure["layout"]}
    convert_to_base64(figure)
    return figure


def _copy(value: Any) -> Any:
    """``value`` with its dicts and lists copied, the arrays and scalars in them shared."""
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


def figure_html(spec: dict) -> str:
    """A figure's <div> and script, as ``go.Figure(spec).to_html`` writes it."""
    return to_html(
        figure_json(spec),
        validate=False,
        full_html=False,
        include_plotlyjs=False,
        default_height="520px",
        config=PLOTLY_CONFIG,
    )


def figure_text(spec: dict) -> str:
    """A figure's JSON text, as ``go.Figure(spec).to_json()`` writes it."""
    return to_json_plotly(figure_json(spec))


#: The partial plotly.js bundle (scatter, bar, scatter3d) that ``make plotly`` builds with
#: tools/plotly-bundle; the web app serves it as static/build/plotly-loopcheck.min.js.
PLOTLY_BUNDLE = Path(__file__).resolve().parent / "build" / "plotly-loopcheck.min.js"


@lru_cache(maxsize=1)
def plotlyjs() -> str:
    """plotly.js, minified, to inline into a page that opens offline: the partial bundle where
    it is built, else the full plotly.js of the plotly package."""
    if PLOTLY_BUNDLE.is_file():
        return PLOTLY_BUNDLE.read_text(encoding="utf-8")
    return get_plotlyjs()
