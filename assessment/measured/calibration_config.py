"""Load and check a calibration config (``schema/calibration.schema.json``) with its trend.

The result, :class:`CalibrationSetup`, holds the FMU and its model description, the trend
resampled to the communication step with every point in the unit of the FMU variable it maps
to, the tuners with bounds and start values, the goals, the calibration classes and the
validation interval as times (s since the epoch). Every problem is reported at once as a
ConfigError, each issue with its JSON pointer.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field
from datetime import datetime
from functools import lru_cache
from pathlib import Path
from typing import Any

import jsonschema

from assessment.config import magnitudes
from assessment.config.schema_rules import fill as _fill
from assessment.config.schema_rules import issue_from as _issue_from
from assessment.errors import ConfigError, ConfigIssue, FmuError
from assessment.fmi import bundled
from assessment.fmi.fmu_description import ModelInfo, describe_model
from assessment.measured.trends import Series, TrendError, model_units, read_trend, resample

SCHEMA_PATH = Path(__file__).parents[1] / "config" / "schema" / "calibration.schema.json"


@lru_cache(maxsize=1)
def calibration_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a calibration config."""
    with SCHEMA_PATH.open(encoding="utf-8") as fh:
        return json.load(fh)


@dataclass(frozen=True)
class Tuner:
    """A parameter to calibrate: bounds (low, high) and start value, in the FMU's unit."""

    name: str
    low: float
    high: float
    start: float
    unit: str | None = None


@dataclass(frozen=True)
class Goal:
    """A measured point against an FMU output, with its weight in the objective."""

    name: str
    measured: str
    simulated: str
    weight: float = 1.0


@dataclass(frozen=True)
class CalibrationClass:
    """A named interval (s since the epoch) with the tuners and goals calibrated on it."""

    name: str
    start: float
    stop: float
    tuners: tuple[str, ...]
    goals: tuple[str, ...]


@dataclass
class CalibrationSetup:
    """Everything a calibration needs, checked (see the module docstring)."""

    data: dict
    fmu_path: Path
    info: ModelInfo
    series: Series
    fixed: dict[str, Any]
    inputs: dict[str, str]
    constant_inputs: dict[str, float]
    tuners: list[Tuner]
    goals: list[Goal]
    classes: list[CalibrationClass]
    validation: tuple[float, float] | None
    notes: list[str] = field(default_factory=list)

    def tuner(self, name: str) -> Tuner:
        return next(t for t in self.tuners if t.name == name)


def load_calibration(source: dict | str | Path) -> CalibrationSetup:
    """Read (a path) or take (a dict) a calibration config, check it against the schema, the
    FMU's model description and the trend, and return the setup. Raises ConfigError."""
    if isinstance(source, dict):
        raw, base = copy.deepcopy(source), Path.cwd()
    else:
        path = Path(source)
        try:
            raw = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError([ConfigIssue("", f"cannot read {path.name}: {exc}")]) from None
        base = path.parent
    schema = calibration_schema()
    issues = _not_finite(raw, "")
    issues += [_issue_from(e) for e in jsonschema.Draft202012Validator(schema).iter_errors(raw)]
    if issues:
        raise ConfigError(sorted(set(issues), key=lambda i: i.pointer))
    data = copy.deepcopy(raw)
    _fill(schema, data, schema)
    fmu_path = _fmu_path(data, base)
    try:
        info = describe_model(fmu_path)
    except FmuError as exc:
        raise ConfigError([ConfigIssue("/fmu", exc.message)]) from None
    issues = _model_issues(data, info)
    if issues:
        raise ConfigError(issues)
    series = _series(data, base, info)
    return _setup(data, fmu_path, info, series)


def _not_finite(value: Any, pointer: str) -> list[ConfigIssue]:
    """A number that is not finite (NaN, Infinity: Python's JSON reads them) anywhere in the
    config, at its pointer."""
    if isinstance(value, float) and not math.isfinite(value):
        return [ConfigIssue(pointer, f"{value} is not a finite number")]
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, list):
        items = enumerate(value)
    else:
        return []
    out = []
    for key, item in items:
        out += _not_finite(item, f"{pointer}/{str(key).replace('~', '~0').replace('/', '~1')}")
    return out


def _fmu_path(data: dict, base: Path) -> Path:
    if ("fmu" in data) == ("model" in data):
        raise ConfigError([ConfigIssue("/fmu", "give either 'fmu' (a file) or 'model'")])
    if "fmu" in data:
        return (base / data["fmu"]).resolve()
    try:
        return bundled.fmu_path(data["model"])
    except (KeyError, ValueError) as exc:
        raise ConfigError([ConfigIssue("/model", f"unknown bundled model: {exc}")]) from None


_INPUT = (("input",), "an input")
_PARAMETER = (("parameter", "structuralParameter"), "a parameter")
_OUTPUT = (("output", "local"), "an output")


def _model_issues(data: dict, info: ModelInfo) -> list[ConfigIssue]:
    """The config's names checked against the FMU's model description, and the tuners'
    bounds and start values."""
    wanted = [(f"/inputs/{var}", var, *_INPUT) for var in data["inputs"]]
    wanted += [(f"/constant_inputs/{var}", var, *_INPUT) for var in data["constant_inputs"]]
    wanted += [(f"/parameters/{var}", var, *_PARAMETER) for var in data["parameters"]]
    wanted += [
        (f"/goals/{i}/simulated", g["simulated"], *_OUTPUT) for i, g in enumerate(data["goals"])
    ]
    issues = [issue for w in wanted if (issue := _kind_issue(info, *w)) is not None]
    for i, t in enumerate(data["tuners"]):
        issues += _tuner_issues(i, t, data, info)
    return issues + _class_issues(data)


def _kind_issue(
    info: ModelInfo, pointer: str, variable: str, kinds: tuple[str, ...], what: str
) -> ConfigIssue | None:
    v = info.variable(variable)
    if v is None:
        return ConfigIssue(pointer, f"'{variable}' is not a variable of {Path(info.path).name}")
    if v.causality not in kinds:
        return ConfigIssue(pointer, f"'{variable}' is {_a(v.causality)}, not {what}")
    return None


def _a(word: str) -> str:
    """``word`` with its indefinite article: "an output", "a parameter"."""
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def _tuner_issues(i: int, tuner: dict, data: dict, info: ModelInfo) -> list[ConfigIssue]:
    issues = []
    issue = _kind_issue(info, f"/tuners/{i}/name", tuner["name"], ("parameter",), "a parameter")
    if issue is not None:
        issues.append(issue)
    first = next(j for j, t in enumerate(data["tuners"]) if t["name"] == tuner["name"])
    if first != i:
        issues.append(
            ConfigIssue(
                f"/tuners/{i}/name", f"'{tuner['name']}' is a tuner already (/tuners/{first})"
            )
        )
    low, high = tuner["bounds"]
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        issues.append(ConfigIssue(f"/tuners/{i}/bounds", "must be [low, high] with low < high"))
        return issues
    if not math.isfinite(high - low):
        issues.append(ConfigIssue(f"/tuners/{i}/bounds", "the range high - low is not finite"))
        return issues
    issues += _declared_range_issues(i, tuner, low, high, info)
    v = info.variable(tuner["name"])
    issues += [
        x
        for x in (
            magnitudes.issue(f"/tuners/{i}/bounds/{j}", b, v, info)
            for j, b in enumerate((low, high))
        )
        if x is not None
    ]
    try:
        start = _start(tuner, data, info)
    except ValueError:
        value = data["parameters"][tuner["name"]]
        pointer = f"/parameters/{tuner['name']}"
        return [*issues, ConfigIssue(pointer, f"{value!r} is not a number (the tuner's start)")]
    if start is not None and not low <= start <= high:
        issues.append(
            ConfigIssue(f"/tuners/{i}/start", f"the start {start:g} lies outside the bounds")
        )
    return issues


def _declared_range_issues(
    i: int, tuner: dict, low: float, high: float, info: ModelInfo
) -> list[ConfigIssue]:
    """The bounds inside the min/max the model description declares for the parameter."""
    v = info.variable(tuner["name"])
    issues = []
    for text, inside, what in (
        (v and v.min, lambda m: low >= m, "min"),
        (v and v.max, lambda m: high <= m, "max"),
    ):
        try:
            declared = float(text) if text is not None else None
        except ValueError:
            declared = None
        if declared is not None and not inside(declared):
            issues.append(
                ConfigIssue(
                    f"/tuners/{i}/bounds",
                    f"[{low:g}, {high:g}] is outside the {what} {declared:g} that "
                    f"{Path(info.path).name} declares for '{tuner['name']}'",
                )
            )
    return issues


def _class_issues(data: dict) -> list[ConfigIssue]:
    """Each class names tuners and goals of the config."""
    goal_names = [g.get("name", g["measured"]) for g in data["goals"]]
    tuner_names = [t["name"] for t in data["tuners"]]
    issues = []
    for i, c in enumerate(data.get("classes", [])):
        issues += [
            ConfigIssue(f"/classes/{i}/tuners/{j}", f"'{t}' is not a tuner")
            for j, t in enumerate(c.get("tuners", []))
            if t not in tuner_names
        ]
        issues += [
            ConfigIssue(f"/classes/{i}/goals/{j}", f"'{g}' is not a goal name")
            for j, g in enumerate(c.get("goals", []))
            if g not in goal_names
        ]
    return issues


def _start(tuner: dict, data: dict, info: ModelInfo) -> float | None:
    """The tuner's start value; ValueError for a held parameter value that is no number."""
    if tuner.get("start") is not None:
        return float(tuner["start"])
    if tuner["name"] in data["parameters"]:
        value = data["parameters"][tuner["name"]]
        if isinstance(value, bool | str):
            raise ValueError(value)
        return float(value)
    v = info.variable(tuner["name"])
    try:
        return None if v is None or v.start is None else float(v.start)
    except ValueError:
        return None


def _series(data: dict, base: Path, info: ModelInfo) -> Series:
    t = data["trend"]
    mapping = {point: var for var, point in data["inputs"].items()}
    mapping.update({g["measured"]: g["simulated"] for g in data["goals"]})
    points = list(mapping)
    try:
        trend = read_trend(
            base / t["file"],
            time_column=t["time_column"],
            timezone=t["timezone"],
            time_format=t["time_format"],
            layout=t["layout"],
            points=points,
            units=t["units"],
            target_units=model_units(info, mapping),
            separator=t["separator"],
            decimal=t["decimal"],
            order=t["order"],
            duplicates=t["duplicates"],
        )
        return resample(
            trend,
            step=data["step"],
            max_gap=data["max_gap"],
            points=points,
            change_of_value=t["change_of_value"],
        )
    except TrendError as exc:
        raise ConfigError([ConfigIssue("/trend/file", exc.message)]) from None


def _time(value: str | float, series: Series, pointer: str) -> float:
    if isinstance(value, int | float):
        return float(series.t[0]) + float(value)
    try:
        dt = datetime.fromisoformat(value)
    except ValueError:
        raise ConfigError([ConfigIssue(pointer, "not an ISO 8601 date-time")]) from None
    if dt.tzinfo is None:
        raise ConfigError([ConfigIssue(pointer, "give the time with its offset, e.g. +01:00")])
    return dt.timestamp()


def _check_period(
    period: tuple[float, float], trend: tuple[float, float], warmup: float, pointer: str
) -> None:
    """A class or the validation interval: start before stop, overlapping the trend (the part
    outside it is left out), and longer there than the warm-up (which is simulated, not
    scored). ConfigError at the pointer."""
    (start, stop), (first, last) = period, trend
    if not start < stop:
        raise ConfigError([ConfigIssue(f"{pointer}/stop", "must be after the start")])
    hours = (last - first) / 3600.0
    for key, t, outside in (("start", start, start >= last), ("stop", stop, stop <= first)):
        if outside:
            offset = (t - first) / 3600.0
            message = (
                f"{offset:.4g} h from the trend's first sample: the interval lies outside the "
                f"trend (0 to {hours:.4g} h)"
            )
            raise ConfigError([ConfigIssue(f"{pointer}/{key}", message)])
    inside = min(stop, last) - max(start, first)
    if warmup >= inside:
        message = (
            f"the warm-up of {warmup:g} s is not shorter than the {inside:g} s of {pointer} "
            "inside the trend: nothing would be scored"
        )
        raise ConfigError([ConfigIssue("/warmup", message)])


def _setup(data: dict, fmu_path: Path, info: ModelInfo, series: Series) -> CalibrationSetup:
    tuners = [
        Tuner(
            t["name"],
            float(t["bounds"][0]),
            float(t["bounds"][1]),
            _start(t, data, info) if _start(t, data, info) is not None else t["bounds"][0],
            info.variable(t["name"]).unit,
        )
        for t in data["tuners"]
    ]
    goals = [
        Goal(g.get("name", g["measured"]), g["measured"], g["simulated"], float(g["weight"]))
        for g in data["goals"]
    ]
    t_first, t_last = float(series.t[0]), float(series.t[-1])
    validation = None
    if "validation" in data:
        v = data["validation"]
        validation = (
            _time(v["start"], series, "/validation/start"),
            _time(v["stop"], series, "/validation/stop"),
        )
        _check_period(validation, (t_first, t_last), data["warmup"], "/validation")
    default_stop = validation[0] if validation and validation[0] > t_first else t_last
    classes = []
    for i, c in enumerate(data.get("classes") or [{"name": "all"}]):
        start = _time(c["start"], series, f"/classes/{i}/start") if "start" in c else t_first
        stop = _time(c["stop"], series, f"/classes/{i}/stop") if "stop" in c else default_stop
        _check_period((start, stop), (t_first, t_last), data["warmup"], f"/classes/{i}")
        classes.append(
            CalibrationClass(
                c["name"],
                start,
                stop,
                tuple(c.get("tuners") or [t.name for t in tuners]),
                tuple(c.get("goals") or [g.name for g in goals]),
            )
        )
    return CalibrationSetup(
        data=data,
        fmu_path=fmu_path,
        info=info,
        series=series,
        fixed=dict(data["parameters"]),
        inputs=dict(data["inputs"]),
        constant_inputs={k: float(v) for k, v in data["constant_inputs"].items()},
        tuners=tuners,
        goals=goals,
        classes=classes,
        validation=validation,
        notes=list(series.notes),
    )
