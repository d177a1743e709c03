"""The controller under test as an FMU (controller type ``fmu``), co-simulated with the system.

A controller FMU is a co-simulation FMU (FMI 2.0 or 3.0) with float inputs for the setpoint r
and the measurement y, optionally inputs for disturbances z (feed-forward), and a float output
u (%). The config maps the names (``$defs/controller_fmu``: ``u``, ``r``, ``y``, ``z``,
``parameters``, ``initial_output``), like the system's mapping. ``fmu`` is a file or a bundled
controller model of the model library ("pid" for FMI 2.0, "pid-fmi3" for FMI 3.0).

Exchange order at each communication point t_k (the master loop calls :meth:`FmuController.step`
before it steps the plant)::

    1. set r_k, y_k (and z_k) into the controller FMU       one call
    2. read u_k from the controller FMU                      one call
    3. step the controller FMU from t_k to t_k + h           it moves to its next sample
    4. (master) set u_k into the system FMU, step it, read y_k+1

A controller's output depends directly on its inputs, so u_k is readable right after step 1 and
acts on the plant over the same step [t_k, t_k + h], as with the built-in PID; the controller's
doStep only updates its internal states (integral, filter, previous measurement).

Bumpless start: :meth:`FmuController.reset` remembers (r0, y0, u0); the first step (which knows
the start time and the disturbances) initialises the FMU at t_0 with the parameter
``initial_output`` set to u0 and the inputs r0, y0, z_0, so a controller that presets its
integrator from them (the bundled pid does) starts at u0 against the setpoint the plant settled
at. Without ``initial_output`` the FMU starts from its own initial state.

Errors: a mapped name the FMU lacks gives FmuError ``fmu_variable_unknown`` with close matches
(ConfigError at load time, see :func:`controller_model_issues`); a wrong kind gives
``fmu_variable_not_input``, ``fmu_variable_not_output`` or ``fmu_variable_type``; an FMU without
co-simulation ``fmu_unsupported``; an unknown bundled name ``controller_fmu_not_found``.
"""

from __future__ import annotations

import difflib
import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from assessment.config.requirements import settable
from assessment.errors import ConfigIssue, FmuError, SimulationError
from assessment.fmi import bundled
from assessment.fmi.fmu_description import FmuWarning, ModelInfo, VariableInfo, describe_model
from models.spec import model_names

if TYPE_CHECKING:  # the FMU layer loads only to run a controller FMU (a config's checks read
    # its description alone), so a web process that checks configs never loads it
    from assessment.fmi.fmu import FmuSystem

_FMI3_SUFFIX = "-fmi3"


class ControllerConfig(Protocol):
    """What this module reads of a config (``assessment.config.loading.Config``, which imports this
    module): the controller type and the config's ``controller`` object."""

    controller_type: str
    controller: Mapping[str, Any]


# --------------------------------------------------------------------------- locating the FMU


def bundled_controllers() -> list[str]:
    """Names a config may give as ``controller.fmu`` for a bundled controller model: "pid"
    (FMI 2.0) and "pid-fmi3" (FMI 3.0) for each controller of the model library."""
    names = model_names("controller")
    return [n for name in names for n in (name, name + _FMI3_SUFFIX)]


def resolve_controller_fmu(fmu_ref: str | Path) -> Path:
    """The controller FMU file: ``fmu_ref`` itself when it is a file, else the bundled
    controller model of that name (built on first use). Raises FmuError
    ``controller_fmu_not_found`` naming the bundled controllers."""
    path = Path(fmu_ref)
    if path.is_file():
        return path
    name = str(fmu_ref)
    known = bundled_controllers()
    if name not in known:
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise FmuError(
            f"controller FMU '{name}' is neither a file nor a bundled controller model "
            f"(bundled: {', '.join(known) or 'none'}){hint}",
            code="controller_fmu_not_found",
            pointer="/controller/fmu",
        )
    if name.endswith(_FMI3_SUFFIX):
        return bundled.fmu_path(name.removesuffix(_FMI3_SUFFIX), fmi_version="3.0")
    return bundled.fmu_path(name)


# --------------------------------------------------------------------------- the mapping


@dataclass(frozen=True)
class ControllerMapping:
    """How the loop maps onto the controller FMU.

    u: the output that is u (%); r, y: the inputs for setpoint and measurement; z: system
    disturbance input -> controller input that receives it; parameters: name -> value applied
    before every run; initial_output: the parameter (or input) set to u0 at the start, or None.
    """

    u: str
    r: str
    y: str
    z: Mapping[str, str] = field(default_factory=dict)
    parameters: Mapping[str, Any] = field(default_factory=dict)
    initial_output: str | None = None

    @classmethod
    def from_config(cls, controller: Mapping[str, Any]) -> ControllerMapping:
        """From the config's ``controller`` object (type ``fmu``)."""
        return cls(
            u=controller["u"],
            r=controller["r"],
            y=controller["y"],
            z=dict(controller.get("z") or {}),
            parameters=dict(controller.get("parameters") or {}),
            initial_output=controller.get("initial_output"),
        )


@dataclass(frozen=True)
class MappingProblem:
    """One problem of a controller mapping: its error code and the issue (pointer, message)."""

    code: str
    issue: ConfigIssue


def _escape(key: str) -> str:
    return key.replace("~", "~0").replace("/", "~1")


def _close(name: str, names: list[str]) -> str:
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
    if not close:
        lowered = {n.lower(): n for n in names}
        close = [lowered[c] for c in difflib.get_close_matches(name.lower(), lowered, n=3)]
    return f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""


def mapping_problems(info: ModelInfo, mapping: ControllerMapping) -> list[MappingProblem]:
    """Every mapped name that ``info`` (the controller FMU's model description) does not have,
    or has with the wrong kind: u a float output, r/y/z float inputs (or tunable parameters),
    initial_output a float parameter or input, parameters existing variables."""
    wanted = [
        ("/controller/u", mapping.u, "output"),
        ("/controller/r", mapping.r, "input"),
        ("/controller/y", mapping.y, "input"),
    ]
    wanted += [(f"/controller/z/{_escape(d)}", name, "input") for d, name in mapping.z.items()]
    if mapping.initial_output is not None:
        wanted.append(("/controller/initial_output", mapping.initial_output, "start"))
    problems = [_role_problem(info, *w) for w in wanted]
    problems += [
        _unknown(info, f"/controller/parameters/{_escape(name)}", name)
        for name in mapping.parameters
        if info.variable(name) is None
    ]
    return [p for p in problems if p is not None] + _shared_inputs(mapping)


def _unknown(info: ModelInfo, pointer: str, name: str) -> MappingProblem:
    names = [v.name for v in info.variables]
    message = f"'{name}' is not a variable of {Path(info.path).name}" + _close(name, names)
    return MappingProblem("fmu_variable_unknown", ConfigIssue(pointer, message))


def _role_problem(info: ModelInfo, pointer: str, name: str, role: str) -> MappingProblem | None:
    """The problem of variable ``name`` mapped at ``pointer`` as the controller's "output",
    an "input" or its "start" (initial output), or None."""
    v = info.variable(name)
    if v is None:
        return _unknown(info, pointer, name)
    what = f"'{name}' is a {v.variability} {v.causality} of type {v.type} in {Path(info.path).name}"
    found = {"output": _output_problem, "input": _input_problem, "start": _start_problem}[role](
        info, v, what
    )
    return None if found is None else MappingProblem(found[0], ConfigIssue(pointer, found[1]))


def _output_problem(info: ModelInfo, v: VariableInfo, what: str) -> tuple[str, str] | None:
    if not v.is_float:
        return "fmu_variable_type", f"{what}, not a float output"
    if v.causality not in ("output", "local"):
        outs = ", ".join(x.name for x in info.outputs if x.is_float) or "none"
        return "fmu_variable_not_output", f"{what}, not an output; its outputs: {outs}"
    return None


def _input_problem(info: ModelInfo, v: VariableInfo, what: str) -> tuple[str, str] | None:
    if v.is_float and settable(v):
        return None
    ins = ", ".join(x.name for x in info.inputs if x.is_float) or "none"
    return (
        "fmu_variable_not_input",
        f"{what}, not a float input (or tunable parameter); its float inputs: {ins}",
    )


def _start_problem(info: ModelInfo, v: VariableInfo, what: str) -> tuple[str, str] | None:
    if v.is_float and v.causality in ("parameter", "input"):
        return None
    return (
        "fmu_variable_not_input",
        f"{what}; the initial output must be a float parameter or input",
    )


def _shared_inputs(mapping: ControllerMapping) -> list[MappingProblem]:
    """A controller input mapped twice (each signal needs its own)."""
    inputs = [("/controller/r", mapping.r), ("/controller/y", mapping.y)]
    inputs += [(f"/controller/z/{_escape(k)}", v) for k, v in mapping.z.items()]
    problems = []
    seen: dict[str, str] = {}
    for pointer, name in inputs:
        if name in seen:
            message = f"'{name}' is mapped at {seen[name]} already; each signal needs its own input"
            problems.append(MappingProblem("fmu_variable_not_input", ConfigIssue(pointer, message)))
        seen.setdefault(name, pointer)
    return problems


def _mapping_error(problems: list[MappingProblem]) -> FmuError:
    issues = [p.issue for p in problems]
    err = FmuError(
        "; ".join(f"{i.pointer}: {i.message}" for i in issues),
        code=problems[0].code,
        pointer=issues[0].pointer,
    )
    err.issues = issues
    return err


def controller_model_issues(cfg: ControllerConfig) -> list[ConfigIssue]:
    """The controller mapping checked against the controller FMU's model description (the
    XML only; no binary is loaded), for ``load_config``. Empty for other controller types; an
    FMU that cannot be read is reported at /controller/fmu."""
    if cfg.controller_type != "fmu":
        return []
    try:
        path = resolve_controller_fmu(cfg.controller["fmu"])
    except FmuError as exc:
        if exc.code == "controller_fmu_not_found":
            return [ConfigIssue("/controller/fmu", exc.message)]
        return []  # a bundled model that cannot be built: reported when the scenario runs
    try:
        info = describe_model(path)
    except FmuError as exc:
        return [ConfigIssue("/controller/fmu", exc.message)]
    return [p.issue for p in mapping_problems(info, ControllerMapping.from_config(cfg.controller))]


# --------------------------------------------------------------------------- the controller


class FmuController:
    """A controller FMU behind the :class:`assessment.loop.controllers.Controller` protocol.

    system: the opened controller FMU (co-simulation); mapping: its names; h: the
    communication step (s). ``warnings`` holds the FMU's quirks as sentences.
    """

    def __init__(self, system: FmuSystem, mapping: ControllerMapping, *, h: float):
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"h must be > 0, got {h}")
        problems = mapping_problems(system.info, mapping)
        if problems:
            raise _mapping_error(problems)
        self.system = system
        self.mapping = mapping
        self.h = float(h)
        self.warnings = list(system.warnings)
        self._z_names = list(mapping.z)  # system disturbance names, as the master passes them
        self._port_in = system.port([mapping.r, mapping.y, *mapping.z.values()])
        self._port_out = system.port([mapping.u])
        self._pending: tuple[float, float, float] | None = None
        self._write: Callable[[], int] | None = None
        self._read: Callable[[], int] | None = None
        self._do_step: Callable[[float, float], int] | None = None

    def reset(self, *, r0: float, y0: float, u0: float) -> None:
        """Prepare a run that starts at setpoint r0 (K), measurement y0 (K) and output u0 (%);
        the FMU is initialised at the first step (which brings the start time and z)."""
        self._pending = (float(r0), float(y0), float(u0))

    def _start(self, t0: float, z: Mapping[str, float]) -> None:
        r0, y0, u0 = self._pending
        m = self.mapping
        parameters = dict(m.parameters)
        if m.initial_output is not None:
            parameters[m.initial_output] = u0
        self.system.parameters = parameters
        inputs = {m.r: r0, m.y: y0}
        inputs.update({name: float(z[d]) for d, name in m.z.items()})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FmuWarning)
            self.system.initialize(t0=t0, inputs=inputs)
        # The raw closures hold the instance pointer of the moment: taken anew for each run.
        self._write = self._port_in.fast()[0]
        self._read = self._port_out.fast()[1]
        self._do_step = self.system.stepper()
        self._pending = None

    def step(self, t: float, r: float, y: float, z: dict[str, float] | None = None) -> float:
        """u (%) at time t (s) from setpoint r, measurement y and the disturbances z (system
        input name -> value); then the controller FMU steps to t + h."""
        z = z or {}
        if self._pending is not None:
            missing = [d for d in self._z_names if d not in z]
            if missing:
                raise SimulationError(
                    f"the controller FMU takes the disturbance(s) {', '.join(missing)} "
                    "(controller.z), but the loop does not supply them",
                    code="controller_input_missing",
                )
            self._start(t, z)
        elif self._write is None:
            raise SimulationError(
                "the controller FMU was stepped before reset()", code="controller_not_reset"
            )
        values = self._port_in.values
        values[0] = r
        values[1] = y
        for j, d in enumerate(self._z_names):
            values[2 + j] = z[d]
        if self._write() > 1:
            raise self.system.failure("setting the controller's inputs failed", t)
        if self._read() > 1:
            raise self.system.failure("reading the controller's output failed", t)
        u = self._port_out.values[0]
        status = self._do_step(t, self.h)
        if status > 1:
            raise self.system.failure(self.system.status_text(status), t)
        return u


def open_controller_fmu(cfg: ControllerConfig, *, h: float) -> FmuController:
    """The controller under test of a config of controller type ``fmu``, for communication
    step ``h`` (s). The FMU is loaded once per process (``fmu.open_system``); each call gives a
    controller that starts with :meth:`FmuController.reset`. Raises FmuError for an FMU that
    cannot be opened or a mapping it does not fit."""
    if cfg.controller_type != "fmu":
        raise ValueError("the controller under test is not an FMU")
    from assessment.fmi.fmu import open_system  # the FMU layer, where a loop runs (see above)

    mapping = ControllerMapping.from_config(cfg.controller)
    path = resolve_controller_fmu(cfg.controller["fmu"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FmuWarning)
        try:
            system = open_system(path, fmi_type="cs")
        except FmuError as exc:
            if exc.code == "fmu_unsupported" and "co-simulation" in exc.message:
                raise FmuError(
                    f"{path.name} does not support co-simulation; a controller FMU is stepped "
                    "with the system every communication step, as co-simulation",
                    code="fmu_unsupported",
                    pointer="/controller/fmu",
                ) from exc
            raise
    controller = FmuController(system, mapping, h=h)
    for w in caught:
        if str(w.message) not in controller.warnings:
            controller.warnings.append(str(w.message))
    return controller
