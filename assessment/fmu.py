"""The only module that talks to fmpy: read, extract once, instantiate once, reset, step.

- :func:`describe_model` reads modelDescription.xml from the zip and never loads a binary (the
  web process uses it on upload).
- :func:`open_system` gives an :class:`FmuSystem`. Per process, an FMU (keyed by its sha256 and
  the interface, co-simulation or model exchange) is extracted once and instantiated once; runs
  start with a reset (fmi2Reset/fmi3Reset), never with free + instantiate: fmpy's freeInstance
  also unloads the shared library, and instantiating again afterwards can crash the process.
- Model exchange is integrated with fmpy's CVode (BDF, variable step, state and time events,
  relative tolerance min(the default experiment's, 1e-8); it never steps past a communication
  point and goes on across the jumps of the inputs there, its error control shortening the
  step, so that its Jacobian is kept; restarted where a run starts and at events):
  the reason to run an FMU as model exchange is usually that it is stiff and its own
  co-simulation solver diverges; an explicit fixed-step method (RK4) would fail on exactly
  those models and would miss events, while CVode's error control and BDF handle both.
- Quirks of FMUs exported by other tools give an :class:`FmuWarning`
  (also kept in ``FmuSystem.warnings`` / ``ModelInfo.warnings``), not a crash: a declared stop
  time (we never pass a stop time to the FMU), a model description that fails strict
  validation, a binary whose file name differs from the model identifier.
- Bad input raises :class:`~assessment.errors.FmuError` naming the file and the cause, with a
  stable code: fmu_not_found, fmu_not_zip, fmu_no_model_description,
  fmu_model_description_invalid, fmu_unsupported, fmu_no_binary, fmu_load_failed,
  fmu_variable_unknown, fmu_variable_not_input, fmu_variable_type.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import itertools
import math
import os
import re
import shutil
import subprocess
import tempfile
import warnings
import zipfile
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping
from ctypes import byref, c_bool, c_double, c_int, c_void_p
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from assessment import archive, sandbox
from assessment.errors import ConfigIssue, FmuError, LoopcheckError, SimulationError
from assessment.rawcalls import STATUS as _STATUS
from assessment.rawcalls import (
    MixedPort,
    NoInput,
    RealPort,
    SolverFailed,
    StateCalls,
    cvode_step_calls,
)
from assessment.requirements import (
    FLOAT_TYPES,
    NUMERIC_TYPES,
    interface_issue,
    interface_of,
    role_issue,
    role_of,
)
from assessment.requirements import unknown_variables as _unknown

INTERFACES = ("auto", "cs", "me")
TERMINATED = 100  # stepper status: an FMI 3 FMU set terminateSimulation


class FmuWarning(UserWarning):
    """A quirk of an FMU that Loopcheck works around (the message says what and how)."""


# --------------------------------------------------------------------------- model description


@dataclass(frozen=True)
class VariableInfo:
    """One model variable as the model description declares it (start as written there)."""

    name: str
    value_reference: int
    causality: str
    variability: str
    type: str
    unit: str | None = None
    start: str | None = None
    description: str | None = None
    min: str | None = None  # the declared range, as written (the variable's, else its type's)
    max: str | None = None

    @property
    def is_float(self) -> bool:
        return self.type in FLOAT_TYPES

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DefaultExperiment:
    """The model description's default experiment (s; None where not given)."""

    start_time: float | None = None
    stop_time: float | None = None
    tolerance: float | None = None
    step_size: float | None = None


@dataclass(frozen=True)
class ModelInfo:
    """What modelDescription.xml says about an FMU (no binary loaded to learn it).

    ``platforms`` are the folders under binaries/ that hold files (e.g. "linux64",
    "x86_64-linux"), ``warnings`` what strict validation found.
    """

    path: str
    fmi_version: str
    model_name: str
    guid: str
    description: str | None
    generation_tool: str | None
    supports_cs: bool
    supports_me: bool
    model_identifier_cs: str | None
    model_identifier_me: str | None
    can_get_and_set_state_cs: bool
    can_get_and_set_state_me: bool
    default_experiment: DefaultExperiment
    variables: tuple[VariableInfo, ...]
    platforms: tuple[str, ...]
    has_sources: bool
    warnings: tuple[str, ...] = ()
    log_categories: tuple[str, ...] = ()

    @property
    def inputs(self) -> list[VariableInfo]:
        return [v for v in self.variables if v.causality == "input"]

    @property
    def outputs(self) -> list[VariableInfo]:
        return [v for v in self.variables if v.causality == "output"]

    @property
    def parameters(self) -> list[VariableInfo]:
        return [v for v in self.variables if v.causality in ("parameter", "structuralParameter")]

    @cached_property
    def _by_name(self) -> dict[str, VariableInfo]:
        return {v.name: v for v in self.variables}

    def variable(self, name: str) -> VariableInfo | None:
        """The variable called ``name``, or None."""
        return self._by_name.get(name)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["variables"] = [v.to_dict() for v in self.variables]
        d["inputs"] = [v.name for v in self.inputs]
        d["outputs"] = [v.name for v in self.outputs]
        d["parameters"] = [v.name for v in self.parameters]
        d["platforms"] = list(self.platforms)
        d["warnings"] = list(self.warnings)
        d["log_categories"] = list(self.log_categories)
        return d


def _float_or_none(value: Any) -> float | None:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


def _check_file(path: Path) -> zipfile.ZipFile:
    if not path.exists():
        raise FmuError(f"{path}: FMU file not found", code="fmu_not_found")
    if not path.is_file():
        raise FmuError(f"{path}: is a folder, not an FMU file", code="fmu_not_zip")
    if not zipfile.is_zipfile(path):
        raise FmuError(
            f"{path.name}: not an FMU (an FMU is a zip archive, this file is not one)",
            code="fmu_not_zip",
        )
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise FmuError(
            f"{path.name}: cannot open the zip archive ({exc})", code="fmu_not_zip"
        ) from exc
    if "modelDescription.xml" not in zf.namelist():
        zf.close()
        raise FmuError(
            f"{path.name}: no modelDescription.xml at the top of the archive, so this is not "
            "an FMU",
            code="fmu_no_model_description",
        )
    return zf


def describe_model(path: str | os.PathLike) -> ModelInfo:
    """Read an FMU's modelDescription.xml (never loads its binary).

    A model description that fails strict (schema) validation but can be read gives an
    FmuWarning and the problems in ``ModelInfo.warnings``. Raises FmuError for a missing file,
    a file that is not a zip, no or unreadable model description, FMI 1.0.
    """
    from fmpy.model_description import ValidationError, read_model_description

    path = Path(path)
    with _check_file(path) as zf:
        names = zf.namelist()
    problems: list[str] = []
    try:
        md = read_model_description(str(path), validate=True)
    except ValidationError as exc:
        problems = [str(p) for p in exc.problems]
        md = None
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exception for XML and version errors
        md = None
        problems = [str(exc)]
    if md is None:
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:  # noqa: BLE001
            if "Unsupported FMI version" in str(exc):
                raise FmuError(
                    f"{path.name}: {exc}; Loopcheck runs FMI 2.0 and 3.0", code="fmu_unsupported"
                ) from exc
            raise FmuError(
                f"{path.name}: modelDescription.xml cannot be read ({exc})",
                code="fmu_model_description_invalid",
            ) from exc
    if md.fmiVersion == "1.0":
        raise FmuError(
            f"{path.name}: FMI 1.0 is not supported; Loopcheck runs FMI 2.0 and 3.0",
            code="fmu_unsupported",
        )
    notes: list[str] = []
    if problems:
        shown = "; ".join(problems[:5]) + (
            f" (+{len(problems) - 5} more)" if len(problems) > 5 else ""
        )
        notes.append(
            f"{path.name}: the model description fails strict validation but is used anyway: "
            f"{shown}"
        )
    de = md.defaultExperiment
    platforms = sorted(
        {
            n.split("/")[1]
            for n in names
            if n.startswith("binaries/") and n.count("/") >= 2 and not n.endswith("/")
        }
    )
    variables = tuple(
        VariableInfo(
            name=v.name,
            value_reference=int(v.valueReference),
            causality=v.causality or "local",
            variability=v.variability or "continuous",
            type=v.type,
            unit=v.unit or getattr(v.declaredType, "unit", None),
            start=None if v.start is None else str(v.start),
            description=v.description,
            min=v.min if v.min is not None else getattr(v.declaredType, "min", None),
            max=v.max if v.max is not None else getattr(v.declaredType, "max", None),
        )
        for v in md.modelVariables
    )
    cs, me = md.coSimulation, md.modelExchange
    info = ModelInfo(
        path=str(path),
        fmi_version=md.fmiVersion,
        model_name=md.modelName,
        guid=md.guid,
        description=md.description,
        generation_tool=md.generationTool,
        supports_cs=cs is not None,
        supports_me=me is not None,
        model_identifier_cs=cs.modelIdentifier if cs else None,
        model_identifier_me=me.modelIdentifier if me else None,
        can_get_and_set_state_cs=bool(cs and cs.canGetAndSetFMUstate),
        can_get_and_set_state_me=bool(me and me.canGetAndSetFMUstate),
        default_experiment=DefaultExperiment(
            start_time=_float_or_none(de and de.startTime),
            stop_time=_float_or_none(de and de.stopTime),
            tolerance=_float_or_none(de and de.tolerance),
            step_size=_float_or_none(de and de.stepSize),
        ),
        variables=variables,
        platforms=tuple(platforms),
        has_sources=any(n.startswith("sources/") and n.endswith(".c") for n in names),
        warnings=tuple(notes),
        log_categories=tuple(c.name for c in md.logCategories),
    )
    for note in notes:
        warnings.warn(note, FmuWarning, stacklevel=2)
    return info


# --------------------------------------------------------------------------- per-process caches

_SHA: dict[tuple[str, int, int], str] = {}
_EXTRACTED: dict[str, Path] = {}
_INSTANCES: dict[tuple[str, str], _Instance] = {}
_INFOS: dict[str, tuple[ModelInfo, list[str]]] = {}


def file_sha256(path: str | os.PathLike) -> str:
    """sha256 of a file (hex), cached per process by path, size and modification time."""
    p = Path(path).resolve()
    st = p.stat()
    key = (str(p), st.st_size, st.st_mtime_ns)
    if key not in _SHA:
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        _SHA[key] = h.hexdigest()
    return _SHA[key]


@contextlib.contextmanager
def _same_working_directory() -> Iterator[None]:
    """fmpy changes into the binary's folder to load it and does not change back when the
    load fails: this puts the process's working directory back on every path."""
    before = os.getcwd()
    try:
        yield
    finally:
        if os.getcwd() != before:
            os.chdir(before)


def _extract_root() -> Path:
    """Where FMUs are unpacked: one folder per FMU content (sha256), shared by every process.

    Worker processes end without running exit handlers, so a per-process temporary folder
    would be left behind by each of them; a folder keyed by content is unpacked once per
    machine and reused. It lives beside the compiled loop ($LOOPCHECK_CACHE_DIR).
    """
    from assessment.native import cache_dir

    root = cache_dir() / "fmus"
    root.mkdir(parents=True, exist_ok=True)
    return root


def _extract(path: Path, sha: str) -> Path:
    if sha not in _EXTRACTED:
        root = _extract_root()
        target = root / sha[:16]
        if not target.exists():
            tmp = Path(tempfile.mkdtemp(dir=root, prefix=".unpacking-"))
            try:
                archive.extract(path, tmp)  # bounded: a zip bomb is refused
                os.replace(tmp, target)  # atomic: a reader sees all of it or nothing
            except OSError:
                if not target.exists():
                    raise
            finally:
                shutil.rmtree(tmp, ignore_errors=True)  # the loser of a race, or a failure
        _EXTRACTED[sha] = target
    return _EXTRACTED[sha]


# --------------------------------------------------------------------------- logging


#: Log categories that carry the FMU's warnings and errors (the FMI standard's logStatus*,
#: and tools' own names for them); call traces and event logs are left off: they would log
#: every call of every step.
_REASON_CATEGORY = re.compile(r"status|error|warning|fatal|discard|assert|singular|nonlinear", re.I)


def debug_categories(info: ModelInfo) -> list[str]:
    """The declared log categories Loopcheck switches on (fmi2SetDebugLogging): those that
    tell why a model fails. Empty when the FMU declares none (logging then stays off, and
    the FMU logs its errors without being asked, as the standard requires)."""
    return [c for c in info.log_categories if _REASON_CATEGORY.search(c)]


@dataclass(frozen=True)
class LogMessage:
    """One message the FMU logged: status (OK..FATAL), category, text."""

    status: str
    category: str
    message: str

    def __str__(self) -> str:
        return f"[{self.status}] {self.message}"


_LOGS: dict[int, deque[LogMessage]] = {}
_LOG_IDS = itertools.count(1)
_FMI2_CALLBACKS: Any = None


def _record(log_id: int, status: int, category: bytes | None, message: bytes | None) -> None:
    log = _LOGS.get(log_id)
    if log is None:
        return
    label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
    log.append(
        LogMessage(
            status=label,
            category=(category or b"").decode("utf-8", "replace"),
            message=(message or b"").decode("utf-8", "replace").strip(),
        )
    )


def _fmi2_logger(env, instance_name, status, category, message) -> None:
    # The FMI 2 logger is variadic; fmpy's native proxy formats the text and calls this with the
    # componentEnvironment that routes the message to its instance's log.
    _record(env or 0, status, category, message)


def _claim_fmi2_logger() -> None:
    """Point fmpy's (single, process-wide) logger proxy back at our logger: other fmpy users
    in the process (e.g. simulate_fmu) may have redirected it."""
    if _FMI2_CALLBACKS is not None:
        from fmpy.fmi2 import fmi2CallbackFunctions
        from fmpy.logging import addLoggerProxy

        cb = fmi2CallbackFunctions()
        cb.logger = _FMI2_CALLBACKS
        addLoggerProxy(byref(cb))


def _fmi2_callbacks(log_id: int):
    """A callbacks struct whose logger routes to log ``log_id`` (kept alive by the caller)."""
    global _FMI2_CALLBACKS
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    if _FMI2_CALLBACKS is None:
        # One Python logger for the whole process: fmpy's proxy keeps a single target.
        _FMI2_CALLBACKS = fmi2CallbackLoggerTYPE(_fmi2_logger)
    cb = fmi2CallbackFunctions()
    cb.logger = _FMI2_CALLBACKS
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = c_void_p(log_id)
    addLoggerProxy(byref(cb))
    return cb


# --------------------------------------------------------------------------- loading


def _missing_libraries(library: Path) -> list[str]:
    """Shared libraries the binary needs that the loader cannot find (from ldd)."""
    ldd = shutil.which("ldd")
    if ldd is None:
        return []
    try:
        out = subprocess.run([ldd, str(library)], capture_output=True, text=True, timeout=20).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    return [line.split("=>")[0].strip() for line in out.splitlines() if "not found" in line]


def _load_error(path: Path, library: Path, rel: str, exc: BaseException) -> FmuError:
    text = str(exc)
    missing = _missing_libraries(library) if library.exists() else []
    if not missing:
        m = re.search(r"([\w.+-]+\.so[\w.]*): cannot open shared object file", text)
        if m and m.group(1) != library.name:
            missing = [m.group(1)]
    if missing:
        cause = (
            f"it needs the shared librar{'y' if len(missing) == 1 else 'ies'} "
            f"{', '.join(missing)}, which this machine lacks; install "
            f"{'it' if len(missing) == 1 else 'them'} or rebuild the FMU"
        )
    else:
        m = re.search(r"undefined symbol: (\w+)", text)
        cause = (
            f"it does not export {m.group(1)}"
            if m
            else text.replace(str(library), rel).replace("Failed to load shared library", "")
        )
    return FmuError(
        f"{path.name}: the binary {rel} cannot be loaded: {cause.strip()}", code="fmu_load_failed"
    )


class _Instance:
    """One loaded library + one FMU instance, for the life of the process."""

    def __init__(self, path: Path, sha: str, info: ModelInfo, kind: str):
        self.path, self.sha, self.info, self.kind = path, sha, info, kind
        self.fmi3 = info.fmi_version.startswith("3")
        self.warnings: list[str] = []
        self.log_id = next(_LOG_IDS)
        self.log: deque[LogMessage] = deque(maxlen=100)
        _LOGS[self.log_id] = self.log
        self.initialized = False
        self.md = None
        self._all_callbacks: list = []
        unzip = _extract(path, sha)
        identifier = info.model_identifier_cs if kind == "cs" else info.model_identifier_me
        library, rel = self._find_binary(unzip, identifier)
        self.library = library
        from fmpy.model_description import read_model_description

        self.md = read_model_description(str(unzip), validate=False)
        cls = self._fmpy_class()
        try:
            with _same_working_directory():
                self.fmu = cls(
                    guid=info.guid,
                    unzipDirectory=str(unzip),
                    modelIdentifier=identifier,
                    instanceName=f"loopcheck{self.log_id}",
                )
        except Exception as exc:  # noqa: BLE001 - fmpy wraps OSError and AttributeError
            raise _load_error(path, library, rel, exc) from exc
        self._instantiate()
        f = self.fmu._functions
        prefix = "fmi3" if self.fmi3 else "fmi2"
        self.set_real_fn = f[f"{prefix}SetFloat64" if self.fmi3 else "fmi2SetReal"]
        self.get_real_fn = f[f"{prefix}GetFloat64" if self.fmi3 else "fmi2GetReal"]
        self.do_step_fn = f.get(f"{prefix}DoStep")
        self.addresses: tuple[int, int, int] | None = None

    def _fmpy_class(self):
        if self.fmi3:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            return FMU3Slave if self.kind == "cs" else FMU3Model
        from fmpy.fmi2 import FMU2Model, FMU2Slave

        return FMU2Slave if self.kind == "cs" else FMU2Model

    def _find_binary(self, unzip: Path, identifier: str) -> tuple[Path, str]:
        import fmpy

        folder = fmpy.platform_tuple if self.fmi3 else fmpy.platform
        bindir = unzip / "binaries" / folder
        expected = bindir / (identifier + fmpy.sharedLibraryExtension)
        rel = f"binaries/{folder}/{expected.name}"
        if expected.is_file():
            return expected, rel
        found = sorted(bindir.glob("*" + fmpy.sharedLibraryExtension)) if bindir.is_dir() else []
        if not found:
            others = ", ".join(self.info.platforms) or "none"
            hint = (
                "; it carries C sources only, which Loopcheck does not build"
                if (self.info.has_sources and not self.info.platforms)
                else ""
            )
            raise FmuError(
                f"{self.path.name}: no binary for this platform (binaries/{folder}/"
                f"{expected.name} is missing; binaries in the FMU: {others}){hint}",
                code="fmu_no_binary",
            )
        like = [p for p in found if identifier.lower() in p.stem.lower()]
        pick = like[0] if len(like) == 1 else found[0] if len(found) == 1 else None
        if pick is None:
            raise FmuError(
                f"{self.path.name}: binaries/{folder} has no {expected.name} and several other "
                f"libraries ({', '.join(p.name for p in found)}); cannot tell which one is the "
                "model",
                code="fmu_no_binary",
            )
        # fmpy loads <modelIdentifier>.so: a link under that name in our private copy does it.
        expected.symlink_to(pick.name)
        self._warn(
            f"{self.path.name}: the binary is named {pick.name}, not {expected.name} as the "
            "model identifier says; using it"
        )
        return expected, f"binaries/{folder}/{pick.name}"

    def _warn(self, text: str) -> None:
        self.warnings.append(text)
        warnings.warn(text, FmuWarning, stacklevel=3)

    def _instantiate(self) -> None:
        categories = debug_categories(self.info)
        try:
            if self.fmi3:
                log_id = self.log_id

                def log3(env, status, category, message):
                    _record(log_id, status, category, message)

                self.fmu.instantiate(logMessage=log3, loggingOn=bool(categories))
            else:
                # Every struct handed to an instance stays alive: a replaced instance is leaked,
                # never freed (see the module docstring).
                self.callbacks = _fmi2_callbacks(self.log_id)
                self._all_callbacks.append(self.callbacks)
                self.fmu.instantiate(callbacks=self.callbacks, loggingOn=bool(categories))
            if categories:
                self.fmu.setDebugLogging(True, categories)
        except Exception as exc:  # noqa: BLE001
            raise FmuError(
                f"{self.path.name}: the FMU cannot be instantiated ({exc}){self.log_text()}",
                code="fmu_load_failed",
            ) from exc

    @staticmethod
    def address(fn) -> int:
        """The C address of a ctypes function."""
        return ctypes.cast(fn, c_void_p).value

    def component_address(self) -> int:
        comp = self.fmu.component
        return comp.value if isinstance(comp, c_void_p) else int(comp)

    def step_address(self) -> int:
        """The address to call for doStep: counted by the sandbox's guard when sandboxed."""
        own = self.address(self.do_step_fn)
        return sandbox.guard_step(self.component_address(), own, fmi3=self.fmi3)

    def log_text(self, last: int = 5) -> str:
        """The FMU's last messages as a clause: its warnings and errors, or if it gave none,
        whatever it logged last."""
        said = [m for m in self.log if m.message]
        worse = [m for m in said if m.status != "OK"]
        msgs = [str(m) for m in (worse or said)[-last:]]
        return ("; the FMU says: " + " | ".join(msgs)) if msgs else ""

    def reset(self) -> None:
        """Back to the instantiated state; a dead instance gets a fresh one (never freed)."""
        if not self.initialized:
            return
        try:
            self.fmu.reset()
        except Exception:  # noqa: BLE001 - e.g. after fmi2Fatal: a new instance, old one leaked
            self._instantiate()
        self.initialized = False


# --------------------------------------------------------------------------- the system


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
    _owner: _Instance | None = field(default=None, repr=False)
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

    def __init__(self, inst: _Instance, parameters: Mapping[str, Any], warnings_: list[str]):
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
        #: While a run is on: step -> the inputs of that step as a phrase, for failures.
        self.inputs_at: Callable[[int], str] | None = None
        self.u_trace: list[float] = []  # u of the Python loop's run, step by step
        self._solver = None
        self._solver_calls: StateCalls | None = None
        self._me_tolerance: float | None = None
        self._solver_component: int | None = None
        self._me_fresh = True  # the next model-exchange step restarts the solver
        self._next_event_time: float | None = None
        self._vr_cache: dict[tuple[str, ...], np.ndarray] = {}
        self._ports: dict[tuple[str, ...], RealPort] = {}

    # ---- names

    @property
    def me_tolerance(self) -> float:
        """CVode's relative tolerance for model exchange: min(the default experiment's (or
        1e-6), 1e-8) unless set (before the first model-exchange step)."""
        if self._me_tolerance is not None:
            return self._me_tolerance
        return min(self.info.default_experiment.tolerance or 1e-6, 1e-8)

    @me_tolerance.setter
    def me_tolerance(self, value: float) -> None:
        self._me_tolerance = float(value)
        self._solver = None

    @property
    def fmi3(self) -> bool:
        return self._inst.fmi3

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

    def bind(self, *, y: str, u: str, r: str | None = None, u_scale: float = 1.0) -> Bus:
        """Map the loop onto the FMU: y an output, u (and r) float inputs. Returns the Bus."""
        mapping = {"/system/y": y, "/system/u": u}
        if r is not None:
            mapping["/system/r"] = r
        self.check_variables(mapping, inputs=[p for p in mapping if p != "/system/y"])
        if not (u_scale > 0 and math.isfinite(u_scale)):
            raise ValueError(f"u_scale must be > 0, got {u_scale}")
        self.bus = Bus(y=y, u=u, r=r, u_scale=float(u_scale))
        return self.bus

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

    def port(self, names: Iterable[str]) -> RealPort | MixedPort:
        """A port over variables ``names``: a RealPort when all are Float64 (one FMI call per
        read or write), else a MixedPort (one call per type); the same names give the same
        port (and buffer)."""
        key = tuple(names)
        port = self._ports.get(key)
        if port is None:
            if self.all_float64(key):
                port = RealPort(self._inst, self.value_references(key).tolist())
            else:
                port = MixedPort(self._inst, [self.variable(n) for n in key])
            self._ports[key] = port
        return port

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
        if not inst.fmi3:
            _claim_fmi2_logger()
        inst.reset()
        self.clear_log()
        try:
            for name, value in self.parameters.items():
                self._set_any(name, value)
            if self.fmi3:
                fmu.enterInitializationMode(startTime=t0)
            else:
                fmu.setupExperiment(startTime=t0)
                fmu.enterInitializationMode()
            for name, value in (inputs or {}).items():
                self._set_any(name, value)
            fmu.exitInitializationMode()
            inst.initialized = True
            if self.fmi_type == "me":
                self._me_start(t0)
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
            port.values[:] = [float(v) for v in floats.values()]
            if port.write() > 1:
                raise self.failure("setting the constant inputs failed", self.time)
        for name, value in values.items():
            if name not in floats:
                try:
                    self._set_any(name, value)
                except FmuError:
                    raise
                except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException
                    raise self.failure(f"setting {name} = {value!r} failed", self.time) from exc

    def _set_any(self, name: str, value: Any) -> None:
        v = self.variable(name)
        fmu, t = self._inst.fmu, v.type
        vr = [v.value_reference]
        if t in FLOAT_TYPES:
            (fmu.setFloat64 if self.fmi3 else fmu.setReal)(vr, [float(value)])
        elif t == "Float32":
            fmu.setFloat32(vr, [float(value)])
        elif t == "Boolean":
            fmu.setBoolean(vr, [bool(value)])
        elif t == "String":
            fmu.setString(vr, [str(value)])
        elif t in ("Integer", "Enumeration") and not self.fmi3:
            fmu.setInteger(vr, [int(value)])
        elif t == "Enumeration":
            fmu.setInt64(vr, [int(value)])
        elif t.startswith(("Int", "UInt")):
            getattr(fmu, f"set{t}")(vr, [int(value)])
        else:
            raise FmuError(
                f"'{name}' has type {t}, which Loopcheck cannot set", code="fmu_variable_type"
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
            self._me_step(t, h)
            return
        # noSetFMUStatePriorToCurrentPoint = false in every doStep: runs restore saved states
        # of earlier points.
        inst = self._inst
        comp = inst.fmu.component
        if inst.fmi3:
            event, term, early, last = c_bool(), c_bool(), c_bool(), c_double()
            status = inst.do_step_fn(
                comp, t, h, False, byref(event), byref(term), byref(early), byref(last)
            )
            if status <= 1 and term.value:
                raise self.failure("the FMU requested termination", t)
        else:
            status = inst.do_step_fn(comp, t, h, 0)
        if status > 1:
            raise self.failure(f"doStep returned {_STATUS[min(status, 5)]}", t)

    def stepper(self) -> Callable[[float, float], int]:
        """step(t, h) -> status as a closure over the raw FMI call for tight loops: 0/1 fine,
        2-5 the FMU's failure status, TERMINATED when an FMI 3 FMU asks to stop (see
        :meth:`status_text`). Model exchange raises SimulationError instead. Take it anew for
        each run: it holds the instance pointer of the moment."""
        if self.fmi_type == "me":

            def me_step(t: float, h: float) -> int:
                self._me_step(t, h)
                return 0

            return me_step
        inst = self._inst
        comp = c_void_p(inst.component_address())
        if inst.fmi3:
            proto = ctypes.CFUNCTYPE(
                c_int, c_void_p, c_double, c_double, c_bool, c_void_p, c_void_p, c_void_p, c_void_p
            )
            fn = proto(inst.step_address())
            flags = [c_bool(), c_bool(), c_bool(), c_double()]
            event, term, early, last = (c_void_p(ctypes.addressof(x)) for x in flags)

            def step(t: float, h: float, flags=flags) -> int:
                status = fn(comp, t, h, False, event, term, early, last)
                return TERMINATED if status <= 1 and flags[1].value else status
        else:
            fn = ctypes.CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)(inst.step_address())

            def step(t: float, h: float) -> int:
                return fn(comp, t, h, 0)

        return step

    @staticmethod
    def status_text(status: int) -> str:
        """What a failing status of :meth:`stepper` means, as a phrase."""
        if status == TERMINATED:
            return "the FMU requested termination"
        return f"doStep returned {_STATUS[status] if 0 <= status < 6 else status}"

    def failure(self, what: str, t: float, *, step: int | None = None) -> SimulationError:
        """A SimulationError for a failed run at time t, with the FMU's messages and hints."""
        where = f"t = {t:g} s" + (f" (step {step})" if step is not None else "")
        text = f"{self.path.name}: simulation failed at {where}: {what}{self._inst.log_text()}"
        if step is not None and self.inputs_at is not None:
            # A read after a step fails on what the step before it was given.
            k = step - 1 if what.startswith("reading") and step > 0 else step
            text += f"; the inputs of step {k}: {self.inputs_at(k)}"
        stop = self.info.default_experiment.stop_time
        if stop is not None and t >= stop - 1e-9 * max(1.0, abs(stop)):
            text += f". The model declares a stop time of {stop:g} s"
        diverged = what.startswith("doStep") or "not a finite number" in what
        if diverged and self.fmi_type == "cs" and self.info.supports_me:
            text += (
                ". The FMU also supports model exchange: models that diverge as co-simulation "
                "(stiff ones) often run with system.fmi_type = 'me'"
            )
        self._inst.initialized = True
        return SimulationError(text)

    # ---- model exchange

    def _me_start(self, t0: float) -> None:
        self._event_iteration()
        self._inst.fmu.enterContinuousTimeMode()
        self._ensure_solver(t0)
        self._me_fresh = True

    def _ensure_solver(self, t0: float) -> None:
        md = self._inst.md
        comp = self._inst.component_address()
        if self._solver is None or self._solver_component != comp:
            from fmpy.sundials import CVodeSolver

            calls = StateCalls(self._inst)
            self._solver = CVodeSolver(
                nx=md.numberOfContinuousStates,
                nz=md.numberOfEventIndicators,
                get_x=calls.get_x,
                set_x=calls.set_x,
                get_dx=calls.get_dx,
                get_z=calls.get_z,
                get_nominals=calls.get_nominals,
                set_time=calls.set_time,
                input=NoInput(),
                startTime=t0,
                relativeTolerance=self.me_tolerance,
                maxNumSteps=5000,
            )
            self._solver_calls, self._solver_component = calls, comp

    def _event_iteration(self) -> None:
        fmu = self._inst.fmu
        update = fmu.updateDiscreteStates if self.fmi3 else fmu.newDiscreteStates
        needed, terminate = True, False
        while needed and not terminate:
            needed, terminate, _, _, defined, next_time = update()
        if terminate:
            raise self.failure("the FMU requested termination at an event", self.time)
        self._next_event_time = next_time if defined else None

    def _me_step(self, t: float, h: float) -> None:
        sandbox.beat(t)
        self._ensure_solver(t)
        me = self._inst.md.modelExchange
        self._needs_completed_step = (
            not me.completedIntegratorStepNotNeeded
            if self.fmi3
            else me.needsCompletedIntegratorStep
        )
        if self._me_fresh:  # a new run, or a restored state: the solver starts there
            self._restart(t)
            self._me_fresh = False
        # CVode never steps past the communication point (it would integrate with the
        # inputs of this step beyond it). At the next one the inputs may jump: the multistep
        # method goes on, its error control shortening the step there, which keeps its
        # Jacobian (a restart would compute it anew by finite differences, one evaluation
        # per state, at every communication point). Should it fail on a jump, the step is
        # made again from a restart at t.
        calls, nx = self._solver_calls, self._solver.nx
        saved = (c_double * nx)()
        calls.get_x(saved, nx)
        cvode_step_calls()[2](self._solver.cvode_mem, t + h)
        try:
            self._me_integrate(t, t + h)
        except SolverFailed:
            calls.set_time(t)
            calls.set_x(saved, nx)
            self._restart(t)
            try:
                self._me_integrate(t, t + h)
            except SolverFailed as exc:
                raise self.failure(exc.args[0], exc.args[1]) from exc

    def _me_integrate(self, t: float, t_end: float) -> None:
        """CVode from t to t_end with the FMU's events; SolverFailed when CVode gives up."""
        fmu, solver, calls = self._inst.fmu, self._solver, self._solver_calls
        time = t
        while time < t_end and not math.isclose(time, t_end, rel_tol=1e-12, abs_tol=1e-12):
            target, time_event = t_end, False
            ne = self._next_event_time
            if ne is not None and ne <= t_end + 1e-12 * max(1.0, abs(t_end)):
                target, time_event = min(ne, t_end), True
            try:
                returned, roots, time = solver.step(time, target)
            except RuntimeError as exc:  # CVode's error: the step could not be made
                calls.failed = None
                raise SolverFailed(str(exc), time) from exc
            state_event = returned and bool(roots.any())  # not the stop time's return
            calls.set_time(time)
            step_event = False
            if self._needs_completed_step:
                step_event, terminate = calls.completed_step()
                if terminate:
                    raise self.failure("the FMU requested termination", time)
            if calls.failed:
                what, calls.failed = calls.failed, None
                raise self.failure(what, time)
            time_event = time_event and math.isclose(time, target, rel_tol=1e-12, abs_tol=1e-12)
            if state_event or time_event or step_event:
                try:
                    fmu.enterEventMode()
                    self._event_iteration()
                    fmu.enterContinuousTimeMode()
                except SimulationError:
                    raise
                except Exception as exc:  # noqa: BLE001 - fmpy's FMICallException
                    raise self.failure(str(exc), time) from exc
                self._restart(time)

    def _restart(self, time: float) -> None:
        """Restart CVode at ``time`` (inputs changed, or an event) with the step it last took
        as its first: its own estimate of a first step costs several evaluations each time."""
        solver, last = self._solver, c_double()
        get_last, set_init, _ = cvode_step_calls()
        get_last(solver.cvode_mem, byref(last))
        solver.reset(time)
        if last.value > 0:
            set_init(solver.cvode_mem, last.value)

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
                    next_event_time=self._next_event_time,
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
            self._next_event_time = state.next_event_time
            self._me_fresh = True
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
                inst.address(f) for f in (inst.do_step_fn, inst.set_real_fn, inst.get_real_fn)
            )
        _, set_real, get_real = inst.addresses
        return (
            3 if inst.fmi3 else 2,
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
    import json
    import select
    import signal

    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: report and leave without running the parent's exit handlers
        os.close(read_end)
        payload: dict = {}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                system = open_system(path, fmi_type=fmi_type, parameters=parameters)
                system.initialize(inputs=inputs)
        except LoopcheckError as exc:
            payload = {**exc.to_dict(), "kind": type(exc).__name__}
        except BaseException as exc:  # noqa: BLE001 - whatever it is, the parent reports it
            payload = {"code": "fmu_load_failed", "message": f"{type(exc).__name__}: {exc}"}
        os.write(write_end, json.dumps(payload).encode())
        os._exit(0)
    os.close(write_end)
    name = Path(path).name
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
            why = f"loading and initialising it did not finish within {timeout:g} s"
        elif os.WIFSIGNALED(status):
            why = f"loading and initialising it crashed the process (signal {os.WTERMSIG(status)})"
        else:
            why = "loading and initialising it ended the process"
        return FmuError(f"{name}: {why}", code="fmu_load_failed")
    payload = json.loads(data)
    if not payload:
        return None
    cls = SimulationError if payload.get("kind") == "SimulationError" else FmuError
    return cls(payload["message"], code=payload["code"], pointer=payload.get("pointer"))


def binary_issue(info: ModelInfo) -> str | None:
    """Why the FMU has no binary for this machine (from the archive's listing), or None."""
    import fmpy

    folder = fmpy.platform_tuple if info.fmi_version.startswith("3") else fmpy.platform
    if folder in info.platforms:
        return None
    name = Path(info.path).name
    others = ", ".join(info.platforms) or "none"
    hint = (
        "; it carries C sources only, which Loopcheck does not build"
        if info.has_sources and not info.platforms
        else "; export it again with a binary for this platform"
    )
    return (
        f"{name} has no binary for this platform (binaries/{folder}/; binaries in the FMU: "
        f"{others}){hint}"
    )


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
    _check_file(path).close()  # the FmuError of a missing or broken file, before hashing it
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
    key = (sha, kind)
    if key not in _INSTANCES:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _INSTANCES[key] = _Instance(path, sha, info, kind)
        for w in caught:
            warnings.warn(w.message, w.category, stacklevel=2)
    inst = _INSTANCES[key]
    return FmuSystem(inst, parameters, notes + inst.warnings)
