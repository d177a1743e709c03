"""The only module that talks to fmpy: read, extract once, instantiate once, reset, step.

- :func:`describe_model` reads modelDescription.xml from the zip and never loads a binary (the
  web process uses it on upload).
- :func:`open_system` gives an :class:`FmuSystem`. Per process, an FMU (keyed by its sha256 and
  the interface, co-simulation or model exchange) is extracted once and instantiated once; runs
  start with a reset (fmi2Reset/fmi3Reset), never with free + instantiate: fmpy's freeInstance
  also unloads the shared library, and instantiating again afterwards can crash the process.
- Model exchange is integrated with fmpy's CVode (BDF, variable step, state and time events,
  relative tolerance min(the default experiment's, 1e-8), restarted at every communication
  point since the inputs jump there):
  the reason to run an FMU as model exchange is usually that it is stiff and its own
  co-simulation solver diverges; an explicit fixed-step method (RK4) would fail on exactly
  those models and would miss events, while CVode's error control and BDF handle both.
- Quirks of FMUs exported by other tools (see the field notes) give an :class:`FmuWarning`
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
import difflib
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
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from assessment import archive, sandbox
from assessment.errors import ConfigIssue, FmuError, SimulationError

FLOAT_TYPES = ("Real", "Float64")
_INPUT_POINTER = re.compile(r"^/system/(u|r|inputs/.+)$|^/doe/disturbances/\d+/variable$")
INTERFACES = ("auto", "cs", "me")
_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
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
        try:
            if self.fmi3:
                log_id = self.log_id

                def log3(env, status, category, message):
                    _record(log_id, status, category, message)

                self.fmu.instantiate(logMessage=log3)
            else:
                # Every struct handed to an instance stays alive: a replaced instance is leaked,
                # never freed (see the module docstring).
                self.callbacks = _fmi2_callbacks(self.log_id)
                self._all_callbacks.append(self.callbacks)
                self.fmu.instantiate(callbacks=self.callbacks)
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
        msgs = [str(m) for m in list(self.log)[-last:] if m.message]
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


class RealPort:
    """Reads or writes a fixed list of float variables in one FMI call (preallocated arrays).

    ``values`` (a ctypes double array of length n) is the buffer: ``write()`` sends it,
    ``read()`` fills it; both return the FMI status (0 OK, 1 warning, > 1 failed).
    """

    def __init__(self, inst: _Instance, vrs: list[int]):
        self._inst = inst
        self.n = len(vrs)
        self.vr = (c_uint * self.n)(*vrs)
        self.values = (c_double * self.n)()
        self._vr_p = ctypes.cast(self.vr, POINTER(c_uint))
        self._val_p = ctypes.cast(self.values, POINTER(c_double))

    def write(self) -> int:
        inst = self._inst
        if inst.fmi3:
            return inst.set_real_fn(inst.fmu.component, self._vr_p, self.n, self._val_p, self.n)
        return inst.set_real_fn(inst.fmu.component, self._vr_p, self.n, self._val_p)

    def read(self) -> int:
        inst = self._inst
        if inst.fmi3:
            return inst.get_real_fn(inst.fmu.component, self._vr_p, self.n, self._val_p, self.n)
        return inst.get_real_fn(inst.fmu.component, self._vr_p, self.n, self._val_p)

    def fast(self) -> tuple[Callable[[], int], Callable[[], int]]:
        """(write, read) as closures over the raw FMI calls with prebuilt arguments, for tight
        loops (about half the cost of a call through fmpy's prototypes). Take them anew for
        each run: they hold the instance pointer of the moment."""
        inst, size = self._inst, c_size_t(self.n)
        comp = c_void_p(inst.component_address())
        vr, val = c_void_p(ctypes.addressof(self.vr)), c_void_p(ctypes.addressof(self.values))
        keep = (self.vr, self.values)  # the closures keep the buffers alive
        if inst.fmi3:
            proto = ctypes.CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p, c_size_t)
            set_fn, get_fn = (
                proto(inst.address(inst.set_real_fn)),
                proto(inst.address(inst.get_real_fn)),
            )

            def write(keep=keep) -> int:
                return set_fn(comp, vr, size, val, size)

            def read(keep=keep) -> int:
                return get_fn(comp, vr, size, val, size)
        else:
            proto = ctypes.CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
            set_fn, get_fn = (
                proto(inst.address(inst.set_real_fn)),
                proto(inst.address(inst.get_real_fn)),
            )

            def write(keep=keep) -> int:
                return set_fn(comp, vr, size, val)

            def read(keep=keep) -> int:
                return get_fn(comp, vr, size, val)

        return write, read


class _NoInput:
    """fmpy's CVode wrapper applies an input table in its root function; ours are set per step."""

    def apply(self, *args, **kwargs) -> None:
        pass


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
        self._solver = None
        self._next_event_time: float | None = None
        self._vr_cache: dict[tuple[str, ...], np.ndarray] = {}
        self._ports: dict[tuple[str, ...], RealPort] = {}

    # ---- names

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
        """Check mapped names against the model description.

        mapping: JSON pointer -> variable name (e.g. {"/system/y": "T_air_out"}). inputs: the
        pointers whose variables must be float inputs (or tunable float parameters); None
        infers them from the config's pointers (/system/u, /system/r, /system/inputs/*,
        /doe/disturbances/*/variable); the others must be floats, parameters excepted.
        Raises FmuError (fmu_variable_unknown; fmu_variable_not_input or fmu_variable_type for
        a wrong kind) with the first pointer and ``issues`` listing every problem, unknown names
        with their close matches. When the mapping holds /system/y and /system/u and nothing is bound yet, binds
        them (call :meth:`bind` for r and u_scale).
        """
        if inputs is None:
            inputs = [p for p in mapping if _INPUT_POINTER.match(p)]
        must_input = set(inputs)
        unknown = [(p, n) for p, n in mapping.items() if self.info.variable(n) is None]
        if unknown:
            raise _unknown(self.info, unknown)
        issues, kinds = [], set()
        for p, n in mapping.items():
            v = self.info.variable(n)
            if p in must_input and not _settable_float(v):
                names = ", ".join(x.name for x in self.info.inputs if x.is_float) or "none"
                kinds.add("fmu_variable_not_input")
                issues.append(
                    ConfigIssue(
                        p,
                        f"'{n}' is a {v.variability} {v.causality} of type {v.type} in "
                        f"{self.path.name}, not a float input (or tunable parameter); its float "
                        f"inputs: {names}",
                    )
                )
            elif p not in must_input and not p.startswith("/system/parameters/"):
                if not v.is_float:
                    kinds.add("fmu_variable_type")
                    issues.append(ConfigIssue(p, f"'{n}' has type {v.type}, not a float"))
        if issues:
            err = FmuError(
                "; ".join(f"{i.pointer}: {i.message}" for i in issues),
                code="fmu_variable_not_input"
                if "fmu_variable_not_input" in kinds
                else "fmu_variable_type",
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

    def port(self, names: Iterable[str]) -> RealPort:
        """A RealPort over float variables ``names`` (one FMI call per read or write); the
        same names give the same port (and buffer)."""
        key = tuple(names)
        port = self._ports.get(key)
        if port is None:
            port = self._ports[key] = RealPort(self._inst, self.value_references(key).tolist())
        return port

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
        float ``inputs`` (name -> value). No stop time is passed (see the field notes)."""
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
        stop = self.info.default_experiment.stop_time
        if stop is not None and t >= stop - 1e-9 * max(1.0, abs(stop)):
            text += f". The model declares a stop time of {stop:g} s"
        if self.fmi_type == "cs" and self.info.supports_me:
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

    def _ensure_solver(self, t0: float) -> None:
        fmu, md = self._inst.fmu, self._inst.md
        if self._solver is None:
            from fmpy.sundials import CVodeSolver

            tol = self.info.default_experiment.tolerance or 1e-6
            self._solver = CVodeSolver(
                nx=md.numberOfContinuousStates,
                nz=md.numberOfEventIndicators,
                get_x=fmu.getContinuousStates,
                set_x=fmu.setContinuousStates,
                get_dx=fmu.getContinuousStateDerivatives if self.fmi3 else fmu.getDerivatives,
                get_z=fmu.getEventIndicators,
                get_nominals=fmu.getNominalsOfContinuousStates,
                set_time=fmu.setTime,
                input=_NoInput(),
                startTime=t0,
                relativeTolerance=min(tol, 1e-8),
                maxNumSteps=5000,
            )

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
        fmu, solver = self._inst.fmu, self._solver
        me = self._inst.md.modelExchange
        self._needs_completed_step = (
            not me.completedIntegratorStepNotNeeded
            if self.fmi3
            else me.needsCompletedIntegratorStep
        )
        t_end = t + h
        time = t
        solver.reset(time)  # the inputs changed at t: restart the multistep method there
        try:
            while time < t_end and not math.isclose(time, t_end, rel_tol=1e-12, abs_tol=1e-12):
                target, time_event = t_end, False
                ne = self._next_event_time
                if ne is not None and ne <= t_end + 1e-12 * max(1.0, abs(t_end)):
                    target, time_event = min(ne, t_end), True
                state_event, _, time = solver.step(time, target)
                fmu.setTime(time)
                step_event = False
                if self._needs_completed_step:
                    step_event, terminate = fmu.completedIntegratorStep(False)
                    if terminate:
                        raise self.failure("the FMU requested termination", time)
                time_event = time_event and math.isclose(time, target, rel_tol=1e-12, abs_tol=1e-12)
                if state_event or time_event or step_event:
                    fmu.enterEventMode()
                    self._event_iteration()
                    fmu.enterContinuousTimeMode()
                    solver.reset(time)
        except SimulationError:
            raise
        except Exception as exc:  # noqa: BLE001 - CVode RuntimeError, FMICallException
            raise self.failure(str(exc), time) from exc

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


def _settable_float(v: VariableInfo) -> bool:
    """A float the master may set between steps: an input, or a tunable parameter."""
    return v.is_float and (
        v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")
    )


def _unknown(info: ModelInfo, pairs: list[tuple[str, str]]) -> FmuError:
    names = [v.name for v in info.variables]
    issues = []
    for pointer, name in pairs:
        close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
        if not close:
            lowered = {n.lower(): n for n in names}
            close = [lowered[c] for c in difflib.get_close_matches(name.lower(), lowered, n=3)]
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        issues.append(
            ConfigIssue(pointer, f"'{name}' is not a variable of {Path(info.path).name}{hint}")
        )
    err = FmuError(
        "; ".join((f"{i.pointer}: " if i.pointer else "") + i.message for i in issues),
        code="fmu_variable_unknown",
        pointer=issues[0].pointer or None,
    )
    err.issues = issues
    return err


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
    if fmi_type == "auto":
        kind = "cs" if info.supports_cs else "me"
    else:
        kind = fmi_type
    if kind == "cs" and not info.supports_cs:
        raise FmuError(
            f"{path.name} does not support co-simulation; use model exchange ('me')",
            code="fmu_unsupported",
        )
    if kind == "me" and not info.supports_me:
        raise FmuError(
            f"{path.name} does not support model exchange; use co-simulation ('cs')",
            code="fmu_unsupported",
        )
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
