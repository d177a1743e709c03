"""Prepared scenarios kept per process, keyed by the config and the scenario's parameters as
JSON with sorted keys.

A worker that ran a scenario re-simulates it for the suggestion's polish, checks and
verification without running its initialization again; the pipeline's and the checks'
per-scenario functions all find their scenario here.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from collections.abc import Mapping
from functools import lru_cache

from assessment.config.loading import Config, load_config
from assessment.loop.scenario import PreparedScenario

#: Prepared scenarios kept per process, most recently used last: the DOE's scenarios (and
#: the points the suggestion's refinement holds) apart from the operating points that the
#: holdout and the falsification search look at once or twice, so that these, hundreds of
#: them, never push out a scenario, which would then be prepared again from its saved
#: output instead of its searched start (the same run to rounding, not to the bit: results
#: would depend on how many processes share the work).
_PREPARED: OrderedDict[tuple[str, str], PreparedScenario] = OrderedDict()
_PREPARED_MAX = 256
_POINTS: OrderedDict[tuple[str, str], PreparedScenario] = OrderedDict()
_POINTS_MAX = 64


@lru_cache(maxsize=8)
def config_from_json(text: str) -> Config:
    """The config of its JSON text, validated once per process."""
    return load_config(json.loads(text), check_model=False)


def prepared(
    config_json: str, parameters_json: str, u_start: float | None = None, *, point: bool = False
) -> PreparedScenario:
    """The prepared scenario of a config and parameters as JSON with sorted keys; ``u_start``,
    the steady output a first run found, spares the search for the start state. ``point``: an
    operating point of the holdout or the falsification, kept apart (see ``_POINTS``)."""
    key = (config_json, parameters_json)
    kept, most = (_POINTS, _POINTS_MAX) if point else (_PREPARED, _PREPARED_MAX)
    prep = _PREPARED.get(key)
    if prep is None:
        prep = kept.get(key)
    if prep is None:
        cfg = config_from_json(config_json)
        prep = PreparedScenario(cfg, json.loads(parameters_json), u_start=u_start)
        kept[key] = prep
        if len(kept) > most:
            kept.popitem(last=False)
    if key in kept:
        kept.move_to_end(key)
    return prep


def prepare(cfg: Config, parameters: Mapping[str, float]) -> PreparedScenario:
    """The prepared scenario of ``cfg`` at ``parameters``, kept per process."""
    return prepared(
        json.dumps(cfg.to_dict(), sort_keys=True), json.dumps(dict(parameters), sort_keys=True)
    )
