"""One FMU loaded in this process: its archive unpacked once per machine, its binary found and
loaded, one instance with our logger, and the raw lifecycle (instantiate, reset, re-instantiate
after a fatal error). :func:`instance` gives it, once per FMU content and interface.

Per process, an FMU (keyed by its sha256 and the interface, co-simulation or model exchange)
is extracted once and instantiated once; runs start with a reset (fmi2Reset/fmi3Reset), never
with free + instantiate: fmpy's freeInstance also unloads the shared library, and
instantiating again afterwards can crash the process. What differs between FMI 2 and FMI 3
is asked of the version's adapter (:mod:`assessment.fmi.fmu_fmi`).

Bad input raises :class:`~assessment.errors.FmuError` naming the file and the cause:
fmu_no_binary, fmu_load_failed. A binary whose file name differs from the model identifier
gives an :class:`~assessment.fmi.fmu_description.FmuWarning` and is used.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Iterator
from ctypes import c_void_p
from pathlib import Path

import fmpy
from fmpy.model_description import read_model_description

from assessment.errors import FmuError
from assessment.fmi import archive
from assessment.fmi.fmu_description import FmuWarning, ModelInfo, debug_categories, platform_folder
from assessment.fmi.fmu_fmi import FmiVersion, address
from assessment.fmi.fmu_fmi2 import Fmi2
from assessment.fmi.fmu_fmi3 import Fmi3
from assessment.fmi.fmu_log import log_text, new_log
from assessment.loop import sandbox
from assessment.loop.native import cache_dir

_SHA: dict[tuple[str, int, int], str] = {}
_EXTRACTED: dict[str, Path] = {}
_INSTANCES: dict[tuple[str, str], FmuInstance] = {}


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


def _version(info: ModelInfo) -> FmiVersion:
    return Fmi3() if info.fmi_version.startswith("3") else Fmi2()


class FmuInstance:
    """One loaded library + one FMU instance, for the life of the process.

    ``fmi``: the version's adapter; ``fmu``: fmpy's object; ``md``: fmpy's model description
    (read without validation from the unpacked folder); ``log``: the instance's last 100
    messages; ``initialized``: whether a run has used it since the last reset.
    """

    def __init__(self, path: Path, sha: str, info: ModelInfo, kind: str):
        self.path, self.sha, self.info, self.kind = path, sha, info, kind
        self.fmi = _version(info)
        self.warnings: list[str] = []
        self.log_id, self.log = new_log()
        self.initialized = False
        unzip = _extract(path, sha)
        identifier = info.model_identifier_cs if kind == "cs" else info.model_identifier_me
        library, rel = self._find_binary(unzip, identifier)
        self.library = library
        self.md = read_model_description(str(unzip), validate=False)
        try:
            with _same_working_directory():
                self.fmu = self.fmi.fmpy_class(kind)(
                    guid=info.guid,
                    unzipDirectory=str(unzip),
                    modelIdentifier=identifier,
                    instanceName=f"loopcheck{self.log_id}",
                )
        except Exception as exc:  # noqa: BLE001 - fmpy wraps OSError and AttributeError
            raise _load_error(path, library, rel, exc) from exc
        self._instantiate()
        f = self.fmu._functions
        self.set_real_fn = f[self.fmi.function_name("Set", "Real")]
        self.get_real_fn = f[self.fmi.function_name("Get", "Real")]
        self.do_step_fn = f.get(f"{self.fmi.prefix}DoStep")
        self.addresses: tuple[int, int, int] | None = None

    def _find_binary(self, unzip: Path, identifier: str) -> tuple[Path, str]:
        folder = platform_folder(self.info.fmi_version)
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
            self.fmi.instantiate(self.fmu, self.log_id, bool(categories))
            if categories:
                self.fmu.setDebugLogging(True, categories)
        except Exception as exc:  # noqa: BLE001
            raise FmuError(
                f"{self.path.name}: the FMU cannot be instantiated ({exc}){self.log_text()}",
                code="fmu_load_failed",
            ) from exc

    def component_address(self) -> int:
        comp = self.fmu.component
        return comp.value if isinstance(comp, c_void_p) else int(comp)

    def step_address(self) -> int:
        """The address to call for doStep: counted by the sandbox's guard when sandboxed."""
        own = address(self.do_step_fn)
        return sandbox.guard_step(self.component_address(), own, fmi3=self.fmi.major == 3)

    def log_text(self, last: int = 5) -> str:
        """The FMU's last messages as a clause (see :func:`assessment.fmi.fmu_log.log_text`)."""
        return log_text(self.log, last)

    def reset(self) -> None:
        """Back to the instantiated state; a dead instance gets a fresh one (never freed)."""
        if not self.initialized:
            return
        try:
            self.fmu.reset()
        except Exception:  # noqa: BLE001 - e.g. after fmi2Fatal: a new instance, old one leaked
            self._instantiate()
        self.initialized = False


def instance(path: Path, sha: str, info: ModelInfo, kind: str) -> FmuInstance:
    """The process's instance of the FMU with content ``sha`` as ``kind`` ("cs" or "me"),
    loaded on first use; the FmuWarnings of loading are raised again at the caller."""
    key = (sha, kind)
    if key not in _INSTANCES:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _INSTANCES[key] = FmuInstance(path, sha, info, kind)
        for w in caught:
            warnings.warn(w.message, w.category, stacklevel=3)
    return _INSTANCES[key]
