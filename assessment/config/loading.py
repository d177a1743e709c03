"""Load and validate an assessment config: JSON Schema + checks across fields -> frozen objects.

The JSON Schema in ``schema/config.schema.json`` is the one contract for the command line, the
web forms and the REST API. Defaults are taken from the schema (never repeated in code) and
written back, so ``Config.to_dict()`` is the complete config that produced a result.
Every problem is reported at once, each with its JSON pointer and a sentence a person understands.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from assessment.acceptance import criteria as acceptance_criteria
from assessment.config import cost, jsonguard, magnitudes
from assessment.config.bacnet import BacnetConfig, bacnet_config, bacnet_issues
from assessment.config.requirements import interface_issue, role_issue
from assessment.config.schema_rules import (  # noqa: F401 - schema and fill_defaults are the API
    SCHEMA_PATH,
    fill_defaults,
    schema,
    validation_issues,
)
from assessment.config.schema_rules import did_you_mean as _did_you_mean
from assessment.config.schema_rules import json_pointer as _pointer
from assessment.doe.signals import check_spec
from assessment.errors import ConfigError, ConfigIssue, FmuError
from assessment.fmi import bundled
from assessment.fmi.fmu_description import binary_issue, describe_model
from assessment.loop.controller_fmu import bundled_controllers, controller_model_issues
from models import list_models
from models.registry import list_system_types, system_type

if TYPE_CHECKING:  # annotations only: fmu is read lazily by model_issues
    from assessment.fmi.fmu_description import ModelInfo

#: KPIs that can serve as the index (eta) and as the reference's objective.
INDEX_KPIS = ("itae", "iae", "ise", "itse")


# --------------------------------------------------------------------------- typed objects


@dataclass(frozen=True)
class Range:
    """A sampled parameter: the DOE draws it from [lo, hi]."""

    lo: float
    hi: float


@dataclass(frozen=True)
class SystemConfig:
    """The controlled system: where its FMU is and how its variables map onto the loop."""

    fmu_path: Path | None  # None when ``model`` names a bundled model not built yet
    model: str | None
    fmi_type: str
    y: str
    u: str
    r: str | None
    inputs: Mapping[str, float | int | bool]
    parameters: Mapping[str, Any]
    outputs: tuple[str, ...]
    u_scale: float = 1.0
    type: str | None = None
    model_version: str | None = None  # label of the model that ``parameters`` make

    def resolve_fmu(self) -> Path:
        """The FMU file; a bundled model is built on first use."""
        if self.fmu_path is not None:
            return self.fmu_path
        return bundled.fmu_path(self.model)


@dataclass(frozen=True)
class PidConfig:
    """Parameters of a PID (the controller under test or the reference)."""

    kp: float
    ti: float | None
    td: float
    u_min: float
    u_max: float
    action: str
    anti_windup: str
    tracking_time: float | None
    derivative_filter: float
    sample_time: float | None

    def with_gains(self, kp: float, ti: float | None, td: float) -> PidConfig:
        """The same PID (limits, action, anti-windup) with other gains."""
        return dataclasses.replace(self, kp=kp, ti=ti, td=td)


@dataclass(frozen=True)
class SignalConfig:
    """One input function (setpoint or disturbance) with its raw spec (ranges unresolved)."""

    function: str
    spec: Mapping[str, Any]
    variable: str | None = None  # FMU input of a disturbance; None for the setpoint

    def ranges(self) -> dict[str, Range]:
        return {
            k: Range(float(v["min"]), float(v["max"]))
            for k, v in self.spec.items()
            if isinstance(v, Mapping) and "min" in v
        }


@dataclass(frozen=True)
class DoeConfig:
    n_scenarios: int
    method: str
    seed: int
    setpoint: SignalConfig
    disturbances: tuple[SignalConfig, ...]


@dataclass(frozen=True)
class ReferenceConfig:
    kp: tuple[float, float]
    ti: tuple[float, float]
    td: tuple[float, float]
    method: str
    max_evaluations: int
    seed: int
    stall_windows: float | None = None


@dataclass(frozen=True)
class SimulationConfig:
    time: float
    initialization_time: float
    step: float
    reference: ReferenceConfig

    @property
    def n_steps(self) -> int:
        """Communication steps from 0 to ``time``."""
        return round(self.time / self.step)

    @property
    def n_init(self) -> int:
        """Communication steps of the initialization phase."""
        return round(self.initialization_time / self.step)


@dataclass(frozen=True)
class WorstCaseConfig:
    count: int
    eta_below: float | None


@dataclass(frozen=True)
class KpiConfig:
    index: str
    worst_cases: WorstCaseConfig
    settling_band: float
    td_tolerance: float


@dataclass(frozen=True)
class Config:
    """A validated config. ``data`` is the complete JSON form (defaults filled, paths absolute)."""

    name: str
    system: SystemConfig
    controller_type: str
    controller: Mapping[str, Any]
    doe: DoeConfig
    simulation: SimulationConfig
    kpi: KpiConfig
    data: Mapping[str, Any] = field(repr=False)

    def to_dict(self) -> dict:
        return copy.deepcopy(dict(self.data))

    def pid(self) -> PidConfig:
        """The controller under test as a PID (type ``pid`` only)."""
        if self.controller_type != "pid":
            raise ValueError("the controller under test is not a built-in PID")
        return _pid_from(self.controller)

    def bacnet(self) -> BacnetConfig:
        """The plant as a BACnet device and the paced loop (type ``bacnet`` only)."""
        if self.controller_type != "bacnet":
            raise ValueError("the controller under test is not a BACnet controller")
        return bacnet_config(self.controller)

    def reference_pid(self, kp: float, ti: float | None, td: float) -> PidConfig:
        """A reference PID: the tested controller's limits and action with other gains."""
        c = self.controller
        base = (
            _pid_from(c)
            if self.controller_type == "pid"
            else _pid_from(
                {
                    "kp": 1.0,
                    "ti": None,
                    "td": 0.0,
                    "u_min": c.get("u_min", 0.0),
                    "u_max": c.get("u_max", 100.0),
                    "action": c.get("action", "direct"),
                }
            )
        )
        return base.with_gains(kp, ti, td)


def _pid_from(c: Mapping[str, Any]) -> PidConfig:
    return PidConfig(
        kp=float(c["kp"]),
        ti=None if c.get("ti") is None else float(c["ti"]),
        td=float(c.get("td", 0.0)),
        u_min=float(c.get("u_min", 0.0)),
        u_max=float(c.get("u_max", 100.0)),
        action=c.get("action", "direct"),
        anti_windup=c.get("anti_windup", "clamping"),
        tracking_time=c.get("tracking_time"),
        derivative_filter=float(c.get("derivative_filter", 10.0)),
        sample_time=c.get("sample_time"),
    )


# --------------------------------------------------------------------------- loading


def load_config(
    source: Mapping[str, Any] | str | Path,
    *,
    base_dir: str | Path | None = None,
    check_model: bool = True,
) -> Config:
    """Validate a config and return it as frozen objects with every default filled in.

    ``source`` is a dict, a path to a JSON file, or JSON text. Relative file paths in the config
    resolve against ``base_dir`` (default: the config file's folder, else the working folder).
    With ``check_model`` the mapped variable names are checked against the FMU's model
    description (the XML only; no binary is loaded), those of a controller FMU too.

    Raises ConfigError with every problem found.
    """
    raw, file_dir = _read(source)
    base = Path(base_dir) if base_dir is not None else (file_dir or Path.cwd())
    merged, issues = _apply_system_type(raw)
    if issues:
        raise ConfigError(issues)
    issues = validation_issues(merged)
    if issues:
        raise ConfigError(issues)
    data = fill_defaults(merged)
    issues = _semantic_issues(data, base) + cost.cost_issues(data)
    issues += acceptance_criteria.expand(data)  # the template's criteria, every setting
    if issues:
        raise ConfigError(issues)
    _absolutise_paths(data, base)
    cfg = _build(data)
    if check_model:
        issues = model_issues(cfg) + controller_model_issues(cfg)
        if issues:
            raise ConfigError(issues)
    return cfg


def _read(source: Mapping[str, Any] | str | Path) -> tuple[dict, Path | None]:
    if isinstance(source, Mapping):
        _refuse_nonfinite(source)  # before the deep copy: it would recurse into any depth
        return copy.deepcopy(dict(source)), None
    text: str
    file_dir: Path | None = None
    if isinstance(source, Path) or (
        isinstance(source, str) and not source.lstrip().startswith("{")
    ):
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError([ConfigIssue("", f"config file {path} does not exist")]) from None
        except OSError as exc:
            raise ConfigError(
                [ConfigIssue("", f"cannot read config file {path}: {exc.strerror}")]
            ) from None
        except UnicodeDecodeError:
            raise ConfigError([ConfigIssue("", f"config file {path} is not UTF-8 text")]) from None
        file_dir = path.resolve().parent
    else:
        text = str(source)
    data = jsonguard.parse(text)  # size and depth limits first
    if not isinstance(data, dict):
        raise ConfigError([ConfigIssue("", "a config must be a JSON object")])
    _refuse_nonfinite(data)
    return data, file_dir


def _refuse_nonfinite(data: Mapping[str, Any]) -> None:
    issues = jsonguard.nonfinite_issues(data)
    if issues:
        raise ConfigError(issues)


def deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict:
    """``override`` over ``base``: objects merge key by key, anything else (lists too) replaces."""
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _apply_system_type(raw: dict) -> tuple[dict, list[ConfigIssue]]:
    """Merge the user's config over the bundled system type it names, if any."""
    system = raw.get("system")
    if isinstance(system, str):
        name, pointer = system, "/system"
        user = dict(raw)
        user["system"] = {"type": name}
    elif isinstance(system, Mapping) and isinstance(system.get("type"), str):
        name, pointer = system["type"], "/system/type"
        user = raw
    else:
        return raw, []
    try:
        preset = system_type(name)
    except KeyError:
        names = [t["name"] for t in list_system_types()]
        hint = _did_you_mean(name, names) or f" (known: {', '.join(names)})"
        return raw, [ConfigIssue(pointer, f"unknown system type '{name}'{hint}")]
    merged = deep_merge(preset, user)
    merged["system"]["type"] = name
    # A setpoint of another function (e.g. constant, for disturbance steps) replaces the
    # preset's instead of merging its parameters into it.
    setpoint = (
        (user.get("doe") or {}).get("setpoint") if isinstance(user.get("doe"), Mapping) else None
    )
    preset_setpoint = (preset.get("doe") or {}).get("setpoint") or {}
    if isinstance(setpoint, Mapping) and setpoint.get("function") != preset_setpoint.get(
        "function"
    ):
        merged["doe"]["setpoint"] = copy.deepcopy(dict(setpoint))
    return merged, []


# --------------------------------------------------------------------------- cross-field checks


def _semantic_issues(data: dict, base: Path) -> list[ConfigIssue]:
    """The checks across fields that the JSON Schema cannot state, in the config's order."""
    system = data["system"]
    return [
        *(_system_issues(system, base) if isinstance(system, dict) else []),
        *_simulation_issues(data["simulation"]),
        *_controller_issues(
            data["controller"],
            data["doe"],
            data["simulation"]["step"],
            base,
            list(system.get("outputs", [])) if isinstance(system, dict) else [],
        ),
        *_holdout_issues(data),
        *_doe_issues(data["doe"], system if isinstance(system, dict) else {}, base),
    ]


def _system_issues(system: Mapping[str, Any], base: Path) -> list[ConfigIssue]:
    issues = []
    if "fmu" not in system and "model" not in system:
        issues.append(
            ConfigIssue("/system", "name the FMU: give 'fmu' (a file) or 'model' (a bundled model)")
        )
    if "fmu" in system and "model" in system:
        issues.append(ConfigIssue("/system/model", "give either 'fmu' or 'model', not both"))
    issues += [
        ConfigIssue(
            f"/system/{key}", f"'{key}' is required: the FMU variable that is the loop's {key}"
        )
        for key in ("y", "u")
        if key not in system
    ]
    if "fmu" in system and not (base / system["fmu"]).is_file():
        issues.append(ConfigIssue("/system/fmu", f"FMU file {base / system['fmu']} does not exist"))
    if "model" in system:
        known = [m if isinstance(m, str) else m.get("name") for m in list_models()]
        if system["model"] not in known:
            hint = _did_you_mean(system["model"], known) or f" (known: {', '.join(known)})"
            issues.append(
                ConfigIssue("/system/model", f"unknown bundled model '{system['model']}'{hint}")
            )
    return issues


def _simulation_issues(sim: Mapping[str, Any]) -> list[ConfigIssue]:
    issues = []
    h, total, init = sim["step"], sim["time"], sim["initialization_time"]
    if init >= total:
        issues.append(
            ConfigIssue(
                "/simulation/initialization_time",
                f"must be less than the simulation time ({total} s), not {init} s",
            )
        )
    issues += [
        ConfigIssue(
            f"/simulation/{key}", f"{val} s is not a whole number of communication steps of {h} s"
        )
        for key, val in (("time", total), ("initialization_time", init))
        if not _whole_multiple(val, h)
    ]
    bounds = sim["reference"]
    issues += [
        ConfigIssue(f"/simulation/reference/{key}", f"lower bound {lo} exceeds upper bound {hi}")
        for key in ("kp", "ti", "td")
        for lo, hi in [bounds[key]]
        if lo > hi
    ]
    lowest = (
        ("kp", bounds["kp"][0] <= 0, "the lower bound of Kp must be greater than 0"),
        ("ti", bounds["ti"][0] <= 0, "the lower bound of Ti must be greater than 0"),
        ("td", bounds["td"][0] < 0, "the lower bound of Td must not be negative"),
    )
    issues += [ConfigIssue(f"/simulation/reference/{k}", m) for k, bad, m in lowest if bad]
    return issues


def _controller_issues(
    ctrl: Mapping[str, Any],
    doe: Mapping[str, Any],
    h: float,
    base: Path,
    system_outputs: Sequence[str] = (),
) -> list[ConfigIssue]:
    issues = []
    if ctrl.get("u_min", 0.0) >= ctrl.get("u_max", 100.0):
        issues.append(
            ConfigIssue("/controller/u_max", f"must be greater than u_min ({ctrl.get('u_min')})")
        )
    sample = ctrl.get("sample_time") if ctrl["type"] == "pid" else None
    if sample is not None and not _whole_multiple(sample, h):
        issues.append(
            ConfigIssue(
                "/controller/sample_time",
                f"{sample} s is not a whole multiple of the communication step {h} s",
            )
        )
    if ctrl["type"] == "fmu":
        issues += _controller_fmu_issues(ctrl, doe, base)
    if ctrl["type"] == "bacnet":
        issues += bacnet_issues(ctrl, system_outputs, [d["variable"] for d in doe["disturbances"]])
    return issues


def _holdout_issues(data: Mapping[str, Any]) -> list[ConfigIssue]:
    held = ((data.get("suggestion") or {}).get("holdout") or {}).get("inputs") or {}
    return [
        ConfigIssue(
            _pointer(["suggestion", "holdout", "inputs", name, "min"]),
            f"min ({rng['min']:g}) is greater than max ({rng['max']:g})",
        )
        for name, rng in held.items()
        if rng["min"] > rng["max"]
    ]


def _doe_issues(doe: Mapping[str, Any], system: Mapping[str, Any], base: Path) -> list[ConfigIssue]:
    """The input functions, and each disturbance driving a variable of its own."""
    signals = [("/doe/setpoint", doe["setpoint"])] + [
        (f"/doe/disturbances/{i}", d) for i, d in enumerate(doe["disturbances"])
    ]
    issues = [i for ptr, spec in signals for i in check_spec(spec, pointer=ptr, base_dir=base)]
    seen: dict[str, int] = {}
    loop = (system.get("u"), system.get("y"), system.get("r"))
    for i, d in enumerate(doe["disturbances"]):
        var = d["variable"]
        if var in seen:
            issues.append(
                ConfigIssue(
                    f"/doe/disturbances/{i}/variable",
                    f"'{var}' is already driven by /doe/disturbances/{seen[var]}",
                )
            )
        seen.setdefault(var, i)
        if var in loop:
            issues.append(
                ConfigIssue(
                    f"/doe/disturbances/{i}/variable",
                    f"'{var}' is the loop's own variable, not a disturbance",
                )
            )
    return issues


def _controller_fmu_issues(ctrl: Mapping[str, Any], doe: Mapping[str, Any], base: Path) -> list:
    """The controller FMU is a file or a bundled controller; z maps disturbances of the DOE."""
    issues = []
    if not (base / ctrl["fmu"]).is_file():
        known = bundled_controllers()
        if ctrl["fmu"] not in known:
            hint = _did_you_mean(ctrl["fmu"], known) or (
                f" (bundled controllers: {', '.join(known)})" if known else ""
            )
            issues.append(
                ConfigIssue(
                    "/controller/fmu",
                    f"controller FMU {base / ctrl['fmu']} does not exist and "
                    f"'{ctrl['fmu']}' is no bundled controller{hint}",
                )
            )
    disturbances = [d["variable"] for d in doe["disturbances"]]
    for key in ctrl.get("z", {}):
        if key not in disturbances:
            hint = _did_you_mean(key, disturbances) or (
                f" (the disturbances: {', '.join(disturbances)})"
                if disturbances
                else " (the config has no disturbances)"
            )
            issues.append(
                ConfigIssue(
                    _pointer(["controller", "z", key]),
                    f"'{key}' is not a disturbance of /doe/disturbances{hint}",
                )
            )
    return issues


def _whole_multiple(value: float, step: float) -> bool:
    n = value / step
    return math.isclose(n, round(n), rel_tol=0, abs_tol=1e-9 * max(1.0, abs(n)))


def _absolutise_paths(data: dict, base: Path) -> None:
    if isinstance(data["system"], dict) and "fmu" in data["system"]:
        data["system"]["fmu"] = str((base / data["system"]["fmu"]).resolve())
    ctrl = data["controller"]
    if ctrl["type"] == "fmu" and (base / ctrl["fmu"]).is_file():
        ctrl["fmu"] = str((base / ctrl["fmu"]).resolve())
    for spec in [data["doe"]["setpoint"], *data["doe"]["disturbances"]]:
        if spec["function"] == "csv" and "file" in spec:
            spec["file"] = str((base / spec["file"]).resolve())


# --------------------------------------------------------------------------- objects


def _build(data: dict) -> Config:
    s = data["system"]
    system = SystemConfig(
        fmu_path=Path(s["fmu"]) if "fmu" in s else None,
        model=s.get("model"),
        fmi_type=s["fmi_type"],
        y=s["y"],
        u=s["u"],
        r=s.get("r"),
        inputs=dict(s["inputs"]),
        parameters=dict(s["parameters"]),
        outputs=tuple(s["outputs"]),
        u_scale=float(s["u_scale"]),
        type=s.get("type"),
        model_version=s.get("model_version"),
    )
    d = data["doe"]
    doe = DoeConfig(
        n_scenarios=d["n_scenarios"],
        method=d["method"],
        seed=d["seed"],
        setpoint=SignalConfig(d["setpoint"]["function"], dict(d["setpoint"])),
        disturbances=tuple(
            SignalConfig(x["function"], dict(x), variable=x["variable"]) for x in d["disturbances"]
        ),
    )
    sim = data["simulation"]
    ref = sim["reference"]
    simulation = SimulationConfig(
        time=float(sim["time"]),
        initialization_time=float(sim["initialization_time"]),
        step=float(sim["step"]),
        reference=ReferenceConfig(
            kp=tuple(ref["kp"]),
            ti=tuple(ref["ti"]),
            td=tuple(ref["td"]),
            method=ref["method"],
            max_evaluations=ref["max_evaluations"],
            seed=d["seed"] if ref["seed"] is None else ref["seed"],
            stall_windows=ref["stall_windows"],
        ),
    )
    k = data["kpi"]
    kpi = KpiConfig(
        index=k["index"],
        worst_cases=WorstCaseConfig(k["worst_cases"]["count"], k["worst_cases"]["eta_below"]),
        settling_band=float(k["settling_band"]),
        td_tolerance=float(k["td_tolerance"]),
    )
    return Config(
        name=data["name"],
        system=system,
        controller_type=data["controller"]["type"],
        controller=dict(data["controller"]),
        doe=doe,
        simulation=simulation,
        kpi=kpi,
        data=data,
    )


def model_issues(cfg: Config) -> list[ConfigIssue]:
    """Mapped names that the FMU's model description does not have (with close matches).

    Reads the model description only. An FMU that cannot be read at all is reported at
    /system/fmu; a bundled model that is not built yet is skipped (it is checked when built).
    """
    path = cfg.system.fmu_path
    if path is None:
        try:
            path = cfg.system.resolve_fmu()
        except Exception:  # noqa: BLE001 - building is checked again when the scenario runs
            return []
    try:
        info = describe_model(path)
    except FmuError as exc:
        return [ConfigIssue("/system/fmu" if cfg.system.fmu_path else "/system/model", exc.message)]
    where = "/system/fmu" if cfg.system.fmu_path else "/system/model"
    issues = []
    problem = interface_issue(info, cfg.system.fmi_type)
    if problem:
        issues.append(ConfigIssue("/system/fmi_type", problem))
    else:
        problem = binary_issue(info)
        if problem:
            issues.append(ConfigIssue(where, problem))
    wanted = [("/system/y", cfg.system.y), ("/system/u", cfg.system.u)]
    if cfg.system.r:
        wanted.append(("/system/r", cfg.system.r))
    wanted += [(_pointer(["system", "inputs", k]), k) for k in cfg.system.inputs]
    wanted += [(_pointer(["system", "parameters", k]), k) for k in cfg.system.parameters]
    wanted += [(f"/system/outputs/{i}", k) for i, k in enumerate(cfg.system.outputs)]
    wanted += [
        (f"/doe/disturbances/{i}/variable", d.variable) for i, d in enumerate(cfg.doe.disturbances)
    ]
    held = ((cfg.data.get("suggestion") or {}).get("holdout") or {}).get("inputs") or {}
    wanted += [(_pointer(["suggestion", "holdout", "inputs", k]), k) for k in held]
    for pointer, name in wanted:
        issue = role_issue(info, pointer, name)
        if issue is not None:
            issues.append(issue)
    issues += parameter_range_issues(info, cfg.system.parameters)
    return issues + magnitudes.config_issues(cfg.data, info)


def parameter_range_issues(info: ModelInfo, parameters: Mapping[str, Any]) -> list[ConfigIssue]:
    """System parameter values outside the min/max that the model description declares."""
    issues = []
    for name, value in parameters.items():
        v = info.variable(name)
        if v is None or isinstance(value, bool) or not isinstance(value, int | float):
            continue
        low = -math.inf if v.min is None else float(v.min)
        high = math.inf if v.max is None else float(v.max)
        if not low <= value <= high:
            pointer = _pointer(["system", "parameters", name])
            issues.append(
                ConfigIssue(
                    pointer,
                    f"'{name}' = {value:g} lies outside [{v.min or '-inf'}, {v.max or 'inf'}], "
                    "the range its model description declares",
                )
            )
    return issues
