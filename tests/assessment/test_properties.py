"""Any input gets a result or a named error, never a traceback (property-based, Hypothesis):
the trend reader on arbitrary text, the config validator on a valid config with any one value
replaced by any JSON value, and the calibration request the same way.

Fixed seed (``derandomize``) and a stated number of examples per property (``EXAMPLES``), so
the suite runs the same cases every time and stays fast."""

from __future__ import annotations

import copy
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from assessment.config.loading import load_config
from assessment.errors import LoopcheckError
from assessment.measured.calibration_config import load_calibration
from assessment.measured.synthetic import reheater_problem
from assessment.measured.trends import read_trend
from tests.assessment.configs import fopdt_config

EXAMPLES = 60
FIXED = settings(
    derandomize=True,
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

#: Numbers a person or a program may send: small, huge, negative, not finite.
NUMBERS = st.one_of(
    st.integers(min_value=-(10**20), max_value=10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e308, -1e308, 1e12, 2**63]),
)
JSON = st.recursive(
    st.one_of(st.none(), st.booleans(), NUMBERS, st.text(max_size=12)),
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)


def _paths(value, prefix=()):
    """Every path (tuple of keys and indices) to a value inside ``value``."""
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, (*prefix, i))


def replaced(doc: dict, path: tuple, value) -> dict:
    out = copy.deepcopy(doc)
    if not path:
        return value
    target = out
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return out


def one_value_replaced(doc: dict):
    """``doc`` with the value at one of its paths replaced by any JSON value (numbers most)."""
    paths = [p for p in _paths(doc) if p]
    return st.tuples(st.sampled_from(paths), st.one_of(NUMBERS, JSON)).map(
        lambda pv: replaced(doc, *pv)
    )


def named(exc: BaseException) -> bool:
    """A project error with a stable code and a message (the CLI, the API print these)."""
    return isinstance(exc, LoopcheckError) and bool(exc.code) and bool(str(exc))


# --------------------------------------------------------------------------- trend reader

CELLS = st.one_of(
    st.sampled_from(["time", "t [s]", "y [degC]", "u [%]", "2026-03-01 10:00:00", "1,5", "x"]),
    st.from_regex(r"-?[0-9]{1,4}([.,][0-9]{1,3})?", fullmatch=True),
    st.text(max_size=8),
)
LINES = st.lists(st.lists(CELLS, min_size=1, max_size=4).map(";".join), max_size=8)


@FIXED
@given(lines=LINES, layout=st.sampled_from(["auto", "wide", "long"]))
def test_the_trend_reader_reads_or_names_the_problem(tmp_path, lines, layout):
    path = tmp_path / "trend.csv"
    path.write_text("\n".join(lines), encoding="utf-8", errors="surrogatepass")
    try:
        trend = read_trend(path, layout=layout, timezone="UTC")
    except LoopcheckError as exc:
        assert named(exc), exc
        assert str(tmp_path) not in str(exc)  # never a server path
    else:
        assert trend is not None


@FIXED
@given(data=st.binary(max_size=200))
def test_the_trend_reader_takes_any_bytes(tmp_path, data):
    path = tmp_path / "bytes.csv"
    path.write_bytes(data)
    try:
        read_trend(path)
    except LoopcheckError as exc:
        assert named(exc), exc


# --------------------------------------------------------------------------- config validator

BASE_CONFIG = fopdt_config(4)


@FIXED
@given(config=one_value_replaced(BASE_CONFIG))
def test_the_config_validator_gives_a_config_or_issues_at_pointers(config):
    try:
        cfg = load_config(config)
    except LoopcheckError as exc:
        assert named(exc), exc
        for issue in getattr(exc, "issues", []):
            assert issue.pointer == "" or issue.pointer.startswith("/"), issue
    else:
        assert math.isfinite(cfg.simulation.step) and cfg.simulation.step > 0


# --------------------------------------------------------------------------- calibration


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    return reheater_problem(tmp_path_factory.mktemp("synthetic-props"), hours=2.0)


#: The parts of a calibration config that are the engineer's request (the web app's form and
#: API send these; the FMU, the trend and the inputs come from the trend's record).
REQUEST = ("parameters", "goals", "tuners", "classes", "validation", "warmup", "max_evaluations")


def calibration_base(problem) -> dict:
    config = copy.deepcopy(problem["config"])
    config["validation"] = {"start": 3600.0, "stop": 5000.0}
    config["warmup"] = 600.0  # the 2 h trend holds 1.48 h of samples: intervals of 1400 s and up
    config["max_evaluations"] = 50
    return config


def test_the_calibration_base_loads(problem):
    assert len(load_calibration(calibration_base(problem)).tuners) == 4


@FIXED
@given(data=st.data())
def test_a_calibration_request_gives_a_setup_or_issues_at_pointers(problem, data):
    base = calibration_base(problem)
    request = {k: base[k] for k in REQUEST}
    changed = data.draw(one_value_replaced(request))
    config = {**base, **(changed if isinstance(changed, dict) else {"goals": changed})}
    try:
        setup = load_calibration(json.loads(json.dumps(config, allow_nan=True)))
    except LoopcheckError as exc:
        assert named(exc), exc
        for issue in getattr(exc, "issues", []):
            assert issue.pointer == "" or issue.pointer.startswith("/"), issue
    else:
        for t in setup.tuners:
            assert math.isfinite(t.low) and math.isfinite(t.high) and t.low < t.high
            assert math.isfinite(t.high - t.low) and t.low <= t.start <= t.high
        assert len({t.name for t in setup.tuners}) == len(setup.tuners)
        first, last = float(setup.series.t[0]), float(setup.series.t[-1])
        for c in setup.classes:
            assert c.start < c.stop and c.start < last and c.stop > first
        assert setup.data["max_evaluations"] <= 20000


#: Bounds of any magnitude: the limit of a tuner without a declared range is 1e9 times the
#: larger of 1 and its declared start (assessment/config/magnitudes.py).
MAGNITUDES = st.one_of(
    st.floats(min_value=-1e308, max_value=1e308, allow_nan=False),
    st.sampled_from([4.5e13, 4.5e13 * (1 + 1e-15), -4.5e13, 1e14, 0.0, 1e307]),
)


@FIXED
@given(low=MAGNITUDES, high=MAGNITUDES)
@pytest.mark.slow
def test_a_tuner_bound_beyond_the_magnitude_limit_is_refused_at_its_pointer(problem, low, high):
    from assessment.config import magnitudes
    from assessment.fmi import bundled
    from assessment.fmi.fmu_description import describe_model

    base = calibration_base(problem)
    name = base["tuners"][1]["name"]  # Q_nom: declared start 45 kW, no min or max
    base["tuners"][1] = {"name": name, "bounds": [low, high], "start": None}
    try:
        setup = load_calibration(base)
    except LoopcheckError as exc:
        setup, issues = None, {i.pointer for i in exc.issues}
    else:
        issues = set()
    most = magnitudes.limit(describe_model(bundled.fmu_path("reheater")).variable(name))
    ordered = low < high and math.isfinite(high - low)  # else refused as not ordered first
    for j, bound in enumerate((low, high)):
        refused = f"/tuners/1/bounds/{j}" in issues
        assert refused == (ordered and abs(bound) > most), (low, high, issues)
    if setup is not None:
        tuner = setup.tuner(name)
        assert abs(tuner.low) <= most and abs(tuner.high) <= most
