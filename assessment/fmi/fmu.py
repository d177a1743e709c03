"""The controlled system: :func:`open_system` gives an :class:`FmuSystem` (check and bind the
loop's variables, initialise, set inputs, step, save and restore states, the raw handles of the
compiled loop); binding it gives the loop its port, :class:`~assessment.fmi.bound.BoundFmu`.
Over the FMU layer below it:

- :mod:`assessment.fmi.fmu_description`: what modelDescription.xml says (:func:`describe_model`,
  read without loading a binary);
- :mod:`assessment.fmi.fmu_instance`: the FMU unpacked, its binary loaded and instantiated once
  per process (runs start with a reset, never with free + instantiate);
- :mod:`assessment.fmi.fmu_fmi` with :mod:`assessment.fmi.fmu_fmi2` and :mod:`assessment.fmi.fmu_fmi3`:
  one adapter per FMI version for what differs between them;
- :mod:`assessment.fmi.fmu_me`: model exchange, integrated with CVode;
- :mod:`assessment.fmi.rawcalls`: the raw FMI calls of the tight loops.

Quirks of FMUs exported by other tools give an
:class:`~assessment.fmi.fmu_description.FmuWarning` (also kept in ``FmuSystem.warnings`` /
``ModelInfo.warnings``), not a crash: a declared stop time (we never pass a stop time to the
FMU), a model description that fails strict validation, a binary whose file name differs from
the model identifier.

Bad input raises :class:`~assessment.errors.FmuError` naming the file and the cause, with a
stable code: fmu_not_found, fmu_not_zip, fmu_no_model_description,
fmu_model_description_invalid, fmu_unsupported, fmu_no_binary, fmu_load_failed,
fmu_variable_unknown, fmu_variable_not_input, fmu_variable_type.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import warnings
from collections.abc import Callable, Iterable, Mapping
from ctypes import c_void_p
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from assessment.config.requirements import (
    NUMERIC_TYPES,
    interface_issue,
    interface_of,
    role_issue,
    role_of,
)
from assessment.config.requirements import unknown_variables as _unknown
from assessment.errors import ConfigIssue, FmuError, LoopcheckError, SimulationError
from assessment.fmi.bound import BoundFmu
from assessment.fmi.fmu_description import (
    FmuWarning,
    ModelInfo,
    VariableInfo,
    describe_model,
    open_archive,
)
from assessment.fmi.fmu_fmi import TERMINATED, address, set_value
from assessment.fmi.fmu_instance import FmuInstance, file_sha256, instance
from assessment.fmi.fmu_log import STATUS, LogMessage, status_name
from assessment.fmi.fmu_me import EventPort, ModelExchange
from assessment.fmi.rawcalls import MixedPort, RealPort
from assessment.loop import sandbox

INTERFACES = ("auto", "cs", "me")
_INFOS: dict[str, tuple[ModelInfo, list[str]]] = {}


@dataclass
class FmuState:
    """A point of a run to come back to: an FMU state handle, or a replay when the FMU cannot
    save its state (the replay re-simulates from the start to the same point).

    time: the simulation time of the point (s).
    """

    time: float
    handle: Any = None
    replay: Callable[[], None] | None = None
    next_event_time: float | None = None
    _owner: FmuInstance | None = field(default=None, repr=False)
    _component: int | None = field(default=None, repr=False)

    @property
    def valid(self) -> bool:
        """Whether the handle still belongs to the live instance (not after a re-instantiation
        that followed a fatal error)."""
        return (
            self.handle is not None
            and self._owner is not None
            and self._owner.component_address() == self._component
        )

    def release(self) -> None:
        """Free the FMU's memory for this state (the handle cannot be used afterwards)."""
        if self.valid:
            try:
                self._owner.fmu.freeFMUState(self.handle)
            except Exception:  # noqa: BLE001 - freeing is best effort
                pass
        self.handle = None

    def __del__(self) -> None:
        # The instance lives as long as the process, so freeing a state here is safe.
        try:
            self.release()
        except Exception:  # noqa: BLE001 - at interpreter exit fmpy may be half gone
            pass


@dataclass(frozen=True)
class Bus:
    """The mapping of the loop onto FMU variables: y (output), u (input, receives u*u_scale),
    r (input receiving the setpoint, optional)."""

    y: str
    u: str
    r: str | None = None
    u_scale: float = 1.0


class FmuSystem:
    """An opened FMU: the controlled system of a loop.

    Attributes: ``path``, ``sha256``, ``info`` (ModelInfo), ``fmi_type`` ("cs" or "me"),
    ``parameters`` (start values applied at every initialisation), ``bus`` (Bus or None),
    ``warnings`` (quirks met, as sentences), ``time`` (s, the current simulation time).
    """

    def __init__(self, inst: FmuInstance, parameters: Mapping[str, Any], warnings_: list[str]):
        self._inst = inst
        self.path = inst.path
        self.sha256 = inst.sha
        self.info = inst.info
        self.fmi_type = inst.kind
        self.parameters = dict(parameters)
        self.warnings = list(warnings_)
        self.bus: Bus | None = None
        self.time = 0.0
        self._warned_horizon = False
        self._me = ModelExchange(self)  # used when fmi_type is "me"
        self._vr_cache: dict[tuple[str, ...], np.ndarray] = {}
        self._ports: dict[tuple[str, ...], RealPort] = {}

    # ---- names

    @property
    def me_tolerance(self) -> float:
        """CVode's relative tolerance for model exchange: min(the default experiment's (or
        1e-6), 1e-8) unless set (before the first model-exchange step)."""
        return self._me.tolerance

    @me_tolerance.setter
    def me_tolerance(self, value: float) -> None:
        self._me.tolerance = value

    @property
    def fmi3(self) -> bool:
        return self._inst.fmi.major == 3

    @property
    def can_save_state(self) -> bool:
        i = self.info
        return i.can_get_and_set_state_cs if self.fmi_type == "cs" else i.can_get_and_set_state_me

    def variable(self, name: str) -> VariableInfo:
        v = self.info.variable(name)
        if v is None:
            raise _unknown(self.info, [("", name)])
        return v

    def check_variables(
        self, mapping: Mapping[str, str], *, inputs: Iterable[str] | None = None
    ) -> None:
        """Check mapped names against the model description by the one rule of
        :data:`ROLE_RULES` (the rule validate applies too).

        mapping: JSON pointer -> variable name (e.g. {"/system/y": "T_air_out"}); each
        pointer's role follows from it (:func:`role_of`). inputs: pointers to check as driven
        inputs (like /system/u) whatever they are called; None: by the pointers alone.
        Raises FmuError (fmu_variable_unknown; fmu_variable_not_input for an input of the wrong
        kind, fmu_variable_type for another field) with the first pointer and ``issues``
        listing every problem, unknown names with their close matches. When the mapping holds
        /system/y and /system/u and nothing is bound yet, binds them (call :meth:`bind` for r
        and u_scale).
        """
        unknown = [(p, n) for p, n in mapping.items() if self.info.variable(n) is None]
        if unknown:
            raise _unknown(self.info, unknown)
        driven = set(inputs or ())
        issues, input_roles = [], False
        for p, n in mapping.items():
            issue = role_issue(self.info, "/system/u" if p in driven else p, n)
            if issue is not None:
                issues.append(ConfigIssue(p, issue.message))
                input_roles |= p in driven or role_of(p) in ("driven", "held")
        if issues:
            err = FmuError(
                "; ".join(f"{i.pointer}: {i.message}" for i in issues),
                code="fmu_variable_not_input" if input_roles else "fmu_variable_type",
                pointer=issues[0].pointer,
            )
            err.issues = issues
            raise err
        if self.bus is None and "/system/y" in mapping and "/system/u" in mapping:
            self.bus = Bus(y=mapping["/system/y"], u=mapping["/system/u"])

    def bind(self, *, y: str, u: str, r: str | None = None, u_scale: float = 1.0) -> BoundFmu:
        """Map the loop onto the FMU: y an output, u (and r) float inputs. Returns the loop's
        port onto this system (``bus`` holds the mapping)."""
        mapping = {"/system/y": y, "/system/u": u}
        if r is not None:
            mapping["/system/r"] = r
        self.check_variables(mapping, inputs=[p for p in mapping if p != "/system/y"])
        if not (u_scale > 0 and math.isfinite(u_scale)):
            raise ValueError(f"u_scale must be > 0, got {u_scale}")
        self.bus = Bus(y=y, u=u, r=r, u_scale=float(u_scale))
        return BoundFmu(self, self.bus)

    def value_references(self, names: Iterable[str]) -> np.ndarray:
        """The value references (uint32 array) of float variables ``names``, cached."""
        key = tuple(names)
        vrs = self._vr_cache.get(key)
        if vrs is None:
            refs = []
            for n in key:
                v = self.variable(n)
                if not v.is_float:
                    raise FmuError(
                        f"'{n}' has type {v.type}, not a float", code="fmu_variable_type"
                    )
                refs.append(v.value_reference)
            vrs = self._vr_cache[key] = np.asarray(refs, dtype=np.uint32)
        return vrs

    def port(self, names: Iterable[str]) -> RealPort | MixedPort | EventPort:
        """A port over variables ``names``: a RealPort when all are Float64 (one FMI call per
        read or write), else a MixedPort (one call per type); for model exchange with
        discrete variables among them an EventPort (those set in event mode). The same names
        give the same port (and buffer)."""
        key = tuple(names)
        port = self._ports.get(key)
        if port is None:
            split = [self.fmi_type == "me" and self.discrete(n) for n in key]
            if any(split):
                cont = [n for n, d in zip(key, split, strict=True) if not d]
                disc = [n for n, d in zip(key, split, strict=True) if d]
                raw = self._raw_port
                port = EventPort(self._me, raw(cont) if cont else None, raw(disc), split)
            else:
                port = self._raw_port(key)
            self._ports[key] = port
        return port

    def _raw_port(self, names: Iterable[str]) -> RealPort | MixedPort:
        """A port whose writes go straight to the FMU (see :meth:`port`)."""
        key = tuple(names)
        if self.all_float64(key):
            return RealPort(self._inst, self.value_references(key).tolist())
        return MixedPort(self._inst, [self.variable(n) for n in key])

    def discrete(self, name: str) -> bool:
        """Whether the variable changes only at events (Booleans, integers, discrete reals,
        parameters): model exchange sets it in event mode."""
        v = self.variable(name)
        return v.variability != "continuous" or not (v.is_float or v.type == "Float32")

    def all_float64(self, names: Iterable[str]) -> bool:
        """Whether every variable of ``names`` is a Float64 (Real): what the compiled loop
        and RealPort exchange."""
        return all(self.variable(n).is_float for n in names)

    # ---- running

    def log_messages(self) -> list[LogMessage]:
        """The FMU's recent log messages (up to 100)."""
        return list(self._inst.log)

    def clear_log(self) -> None:
        self._inst.log.clear()

    def solver_note(self) -> str | None:
        """Model exchange: what CVode met in this system's runs so far (its messages counted,
        the first and the last with their times; refused derivative evaluations it recovered
        from), as a sentence; None when nothing (or co-simulation)."""
        return self._me.note() if self.fmi_type == "me" else None

    def warn_horizon(self, t_end: float) -> None:
        """Warn once when the model declares a stop time before ``t_end`` (s)."""
        stop = self.info.default_experiment.stop_time
        if stop is not None and t_end > stop and not self._warned_horizon:
            self._warned_horizon = True
            self._warn(
                f"{self.path.name} declares a stop time of {stop:g} s; Loopcheck runs it to "
                f"{t_end:g} s and never passes a stop time to the FMU"
            )

    def _warn(self, text: str) -> None:
        self.warnings.append(text)
        warnings.warn(text, FmuWarning, stacklevel=3)

    def initialize(self, *, t0: float = 0.0, inputs: Mapping[str, float] | None = None) -> None:
        """Reset the instance and initialise it at time t0 (s) with the parameters and the
        float ``inputs`` (name -> value). No stop time is passed: FMUs that declare one may refuse to run past it."""
        inst, fmu = self._inst, self._inst.fmu
        inst.fmi.before_run()
        inst.reset()
        self.clear_log()
        try:
            for name, value in self.parameters.items():
                self._set_any(name, value)
            inst.fmi.enter_initialization(fmu, t0)
            for name, value in (inputs or {}).items():
                self._set_any(name, value)
            fmu.exitInitializationMode()
            inst.initialized = True
            if self.fmi_type == "me":
                self._me.start(t0)
        except FmuError:
            raise
        except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
            inst.initialized = True  # so the next run resets first
            raise SimulationError(
                f"{self.path.name}: initialisation failed ({exc}){inst.log_text()}",
                code="simulation_init_failed",
            ) from exc
        self.time = float(t0)

    def set_inputs(self, values: Mapping[str, Any]) -> None:
        """Set inputs now (name -> value): the floats in one call, others one by one.
        Raises SimulationError when the FMU refuses."""
        floats = {n: v for n, v in values.items() if self.variable(n).type in NUMERIC_TYPES}
        if floats:
            port = self.port(list(floats))
            if isinstance(port, EventPort):
                port.forget()  # set them whatever the FMU had before
            port.values[:] = [float(v) for v in floats.values()]
            if port.write() > 1:
                raise self.failure("setting the constant inputs failed", self.time)
        others = {n: v for n, v in values.items() if n not in floats}
        if others and self.fmi_type == "me" and self._inst.initialized:
            self._me.in_event_mode(lambda: self._set_others(others), "setting the inputs")
        elif others:
            self._set_others(others)

    def _set_others(self, values: Mapping[str, Any]) -> int:
        """Set inputs of types without a port (Strings, ...) one by one; 0 (FMI OK)."""
        for name, value in values.items():
            try:
                self._set_any(name, value)
            except FmuError:
                raise
            except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
                raise self.failure(f"setting {name} = {value!r} failed", self.time) from exc
        return 0

    def _set_any(self, name: str, value: Any) -> None:
        v = self.variable(name)
        if not set_value(self._inst.fmi, self._inst.fmu, v.type, [v.value_reference], value):
            raise FmuError(
                f"'{name}' has type {v.type}, which Loopcheck cannot set",
                code="fmu_variable_type",
            )

    def get_value(self, name: str) -> float:
        """The current value of one float variable."""
        port = self.port([name])
        if port.read() > 1:
            raise self.failure(f"reading {name} failed", self.time)
        return float(port.values[0])

    def do_step(self, t: float, h: float) -> None:
        """Advance from t to t + h (s): fmi2DoStep/fmi3DoStep, or CVode for model exchange.

        Raises SimulationError with the FMU's own messages.
        """
        sandbox.beat(t)
        if self.fmi_type == "me":
            self._me.step(t, h)
            return
        # noSetFMUStatePriorToCurrentPoint = false in every doStep: runs restore saved states
        # of earlier points.
        inst = self._inst
        status = inst.fmi.do_step(inst.do_step_fn, inst.fmu.component, t, h)
        if status == TERMINATED:
            raise self.failure("the FMU requested termination", t)
        if status > 1:
            raise self.failure(f"doStep returned {STATUS[min(status, 5)]}", t)

    def stepper(self) -> Callable[[float, float], int]:
        """step(t, h) -> status as a closure over the raw FMI call for tight loops: 0/1 fine,
        2-5 the FMU's failure status, TERMINATED when an FMI 3 FMU asks to stop (see
        :meth:`status_text`). Model exchange raises SimulationError instead. Take it anew for
        each run: it holds the instance pointer of the moment."""
        if self.fmi_type == "me":

            def me_step(t: float, h: float) -> int:
                self._me.step(t, h)
                return 0

            return me_step
        inst = self._inst
        return inst.fmi.stepper(inst.step_address(), c_void_p(inst.component_address()))

    @staticmethod
    def status_text(status: int) -> str:
        """What a failing status of :meth:`stepper` means, as a phrase."""
        if status == TERMINATED:
            return "the FMU requested termination"
        return f"doStep returned {status_name(status)}"

    def failure(
        self,
        what: str,
        t: float,
        *,
        step: int | None = None,
        inputs_at: Callable[[int], str] | None = None,
    ) -> SimulationError:
        """A SimulationError for a failed run at time t, with the FMU's messages and hints;
        ``inputs_at(k)`` names the inputs of step k of the run (a failed step's)."""
        where = f"t = {t:g} s" + (f" (step {step})" if step is not None else "")
        text = f"{self.path.name}: simulation failed at {where}: {what}{self._inst.log_text()}"
        if step is not None and inputs_at is not None:
            # A read after a step fails on what the step before it was given.
            k = step - 1 if what.startswith("reading") and step > 0 else step
            text += f"; the inputs of step {k}: {inputs_at(k)}"
        stop = self.info.default_experiment.stop_time
        at_stop = stop is not None and t >= stop - 1e-9 * max(1.0, abs(stop))
        if at_stop:
            text += f". The model declares a stop time of {stop:g} s"
        diverged = what.startswith("doStep") or "not a finite number" in what
        if diverged and not at_stop and self.fmi_type == "cs" and self.info.supports_me:
            text += (
                ". The FMU also supports model exchange: models that diverge as co-simulation "
                "(stiff ones) often run with system.fmi_type = 'me'"
            )
        self._inst.initialized = True
        return SimulationError(text)

    # ---- state

    def get_state(self, *, replay: Callable[[], None] | None = None) -> FmuState:
        """Save the current point. Without FMU state support the point is kept as ``replay``
        (a callable that re-simulates to it), which set_state calls; with it, replay is the
        fallback should the handle be lost."""
        if self.can_save_state:
            try:
                handle = self._inst.fmu.getFMUState()
                return FmuState(
                    self.time,
                    handle=handle,
                    replay=replay,
                    next_event_time=self._me.next_event_time,
                    _owner=self._inst,
                    _component=self._inst.component_address(),
                )
            except Exception as exc:  # noqa: BLE001
                self._warn(
                    f"{self.path.name}: saving the FMU state failed ({exc}); re-simulating "
                    "to the saved point instead"
                )
        if replay is None:
            raise SimulationError(
                f"{self.path.name} cannot save its state and no replay was given",
                code="simulation_state_unsupported",
            )
        return FmuState(self.time, replay=replay)

    def set_state(self, state: FmuState) -> None:
        """Return to a saved point (restores the FMU state, or re-simulates to it)."""
        if state.handle is not None and state._owner is self._inst and not state.valid:
            state.handle = None  # the instance was re-created after a fatal error
        if state.handle is not None:
            if state._owner is not self._inst:
                raise ValueError("the state belongs to another FMU instance")
            try:
                self._inst.fmu.setFMUState(state.handle)
            except Exception as exc:  # noqa: BLE001
                raise SimulationError(
                    f"{self.path.name}: restoring the FMU state failed ({exc})"
                    f"{self._inst.log_text()}"
                ) from exc
            self._inst.initialized = True
            self.time = state.time
            self._me.next_event_time = state.next_event_time
            self._me.fresh = True
        elif state.replay is not None:
            state.replay()
        else:
            raise SimulationError(
                f"{self.path.name}: the saved state is gone (released, or the FMU was "
                "re-instantiated after a fatal error) and cannot be replayed",
                code="simulation_state_lost",
            )

    # ---- compiled loop

    def native_handles(self) -> tuple[int, int, int, int, int]:
        """(fmi major version, instance pointer, doStep, setReal/Float64, getReal/Float64
        addresses) for the compiled loop; co-simulation only."""
        inst = self._inst
        if self.fmi_type != "cs":
            raise ValueError("the compiled loop steps co-simulation FMUs only")

        if inst.addresses is None:
            inst.addresses = tuple(
                address(f) for f in (inst.do_step_fn, inst.set_real_fn, inst.get_real_fn)
            )
        _, set_real, get_real = inst.addresses
        return (
            inst.fmi.major,
            inst.component_address(),
            inst.step_address(),
            set_real,
            get_real,
        )


def probe(
    path: str | os.PathLike,
    *,
    fmi_type: str = "auto",
    parameters: Mapping[str, Any] | None = None,
    inputs: Mapping[str, Any] | None = None,
    timeout: float = 120.0,
) -> LoopcheckError | None:
    """Load, instantiate and initialise the FMU once, in a child process (an FMU that crashes
    or hangs takes only the child), as every run will: the error a run would meet, or None.

    parameters and inputs: start values, as :func:`open_system` and
    :meth:`FmuSystem.initialize` take them. timeout: s before the child is killed.
    """

    def work() -> None:
        system = open_system(path, fmi_type=fmi_type, parameters=parameters)
        system.initialize(inputs=inputs)

    return _in_child(work, Path(path).name, "loading and initialising it", timeout)


def probe_stop_time(
    path: str | os.PathLike,
    *,
    step: float,
    fmi_type: str = "auto",
    parameters: Mapping[str, Any] | None = None,
    inputs: Mapping[str, Any] | None = None,
    timeout: float = 120.0,
) -> LoopcheckError | None:
    """Whether the FMU runs past the stop time its default experiment declares: initialised
    one ``step`` (s) before it, two steps across it, in a child process. The error it meets
    (some tools' FMUs refuse to run past their stop time), or None (none declared, or it
    runs on)."""

    def work() -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            system = open_system(path, fmi_type=fmi_type, parameters=parameters)
        stop = system.info.default_experiment.stop_time
        if stop is None:
            return
        t0 = max(stop - step, system.info.default_experiment.start_time or 0.0)
        system.initialize(t0=t0, inputs=inputs)
        for k in range(2):
            system.do_step(t0 + k * step, step)

    return _in_child(work, Path(path).name, "running it across its stop time", timeout)


def _in_child(work: Callable[[], None], name: str, doing: str, timeout: float):
    """Run ``work`` in a forked child: the LoopcheckError it raised (or one for a crash, a
    hang past ``timeout`` s, any other exception), or None."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: report and leave without running the parent's exit handlers
        os.close(read_end)
        payload: dict = {}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                work()
        except LoopcheckError as exc:
            payload = {**exc.to_dict(), "kind": type(exc).__name__}
        except BaseException as exc:  # noqa: BLE001 - whatever it is, the parent reports it
            payload = {"code": "fmu_load_failed", "message": f"{type(exc).__name__}: {exc}"}
        os.write(write_end, json.dumps(payload).encode())
        os._exit(0)
    os.close(write_end)
    try:
        ready, _, _ = select.select([read_end], [], [], timeout)
        data = b""
        if ready:
            while chunk := os.read(read_end, 1 << 16):
                data += chunk
        else:
            os.kill(pid, signal.SIGKILL)
    finally:
        os.close(read_end)
        _, status = os.waitpid(pid, 0)
    if not data:
        if not ready:
            why = f"{doing} did not finish within {timeout:g} s"
        elif os.WIFSIGNALED(status):
            why = f"{doing} crashed the process (signal {os.WTERMSIG(status)})"
        else:
            why = f"{doing} ended the process"
        return FmuError(f"{name}: {why}", code="fmu_load_failed")
    payload = json.loads(data)
    if not payload:
        return None
    cls = SimulationError if payload.get("kind") == "SimulationError" else FmuError
    return cls(payload["message"], code=payload["code"], pointer=payload.get("pointer"))


def open_system(
    path: str | os.PathLike,
    *,
    fmi_type: str = "auto",
    parameters: Mapping[str, Any] | None = None,
) -> FmuSystem:
    """Open an FMU as the controlled system.

    fmi_type: "cs" (co-simulation), "me" (model exchange, integrated with CVode) or "auto"
    (co-simulation if the FMU has it). parameters: name -> start value, applied at every
    initialisation (FmuError fmu_variable_unknown with pointer /system/parameters/NAME for an
    unknown name). The library is loaded and instantiated once per process and FMU; each
    FmuSystem shares that instance and resets it when a run starts.
    """
    if fmi_type not in INTERFACES:
        raise ValueError(f"fmi_type must be one of {INTERFACES}, got {fmi_type!r}")
    path = Path(path)
    open_archive(path).close()  # the FmuError of a missing or broken file, before hashing it
    sha = file_sha256(path)
    if sha not in _INFOS:  # parse and validate the model description once per process
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            info = describe_model(path)
        _INFOS[sha] = (info, [str(w.message) for w in caught if w.category is FmuWarning])
    info, notes = _INFOS[sha]
    for note in notes:
        warnings.warn(note, FmuWarning, stacklevel=2)
    problem = interface_issue(info, fmi_type)
    if problem:
        raise FmuError(problem, code="fmu_unsupported", pointer="/system/fmi_type")
    kind = interface_of(info, fmi_type)
    parameters = dict(parameters or {})
    unknown = [(f"/system/parameters/{n}", n) for n in parameters if info.variable(n) is None]
    if unknown:
        raise _unknown(info, unknown)
    inst = instance(path, sha, info, kind)
    return FmuSystem(inst, parameters, notes + inst.warnings)
