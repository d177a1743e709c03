"""Build the bundled models into FMUs with gcc: offline, reproducible, safe to run in parallel.

Each model gives two files in the build folder: ``<name>.fmu`` (FMI 2.0, co-simulation and
model exchange in one) and ``<name>-fmi3.fmu`` (FMI 3.0, both interfaces). The same sources
give the same bytes: fixed zip timestamps and order, no dates in the model description.
"""

from __future__ import annotations

import contextlib
import fcntl
import importlib.util
import os
import platform
import shutil
import subprocess
import tempfile
import zipfile
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .spec import (
    COMMON_DIR,
    MODELS_DIR,
    ModelSpec,
    generate_header,
    generate_model_description,
    load_spec,
    model_names,
)

BUILD_DIR = MODELS_DIR / "build"
FMI_VERSIONS = ("2.0", "3.0")
CFLAGS = ["-std=gnu11", "-Wall", "-Werror", "-O2", "-fPIC", "-shared", "-fvisibility=hidden"]
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class BuildError(Exception):
    """A bundled model that cannot be built (unknown name, no compiler, a failed compile).

    ``code`` is stable (gcc_missing, model_build_failed, model_unknown, ...); ``message`` is a
    sentence a person understands. The model library imports nothing of the engine: the engine
    turns this into its FmuError (``assessment.fmi.bundled``).
    """

    def __init__(self, message: str, *, code: str):
        super().__init__(message)
        self.message = message
        self.code = code


def _error(message: str, code: str) -> BuildError:
    return BuildError(message, code=code)


def fmu_filename(name: str, fmi_version: str = "2.0") -> str:
    """``fopdt.fmu`` for FMI 2.0, ``fopdt-fmi3.fmu`` for FMI 3.0."""
    if fmi_version not in FMI_VERSIONS:
        raise _error(
            f"unsupported FMI version {fmi_version!r}; use one of {', '.join(FMI_VERSIONS)}",
            "fmi_version_unsupported",
        )
    return f"{name}.fmu" if fmi_version == "2.0" else f"{name}-fmi3.fmu"


def fmi_headers_dir() -> Path:
    """fmpy's copy of the FMI 2.0 and 3.0 headers (2-clause BSD), used at build time only."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or spec.origin is None:
        raise _error("fmpy is not installed: it provides the FMI headers", "fmi_headers_missing")
    path = Path(spec.origin).parent / "c-code"
    if not (path / "fmi2Functions.h").is_file() or not (path / "fmi3Functions.h").is_file():
        raise _error(f"the FMI headers are missing in {path}", "fmi_headers_missing")
    return path


def _platform_folder(fmi_version: str) -> str:
    machine = platform.machine().lower()
    if platform.system() != "Linux":
        raise _error(
            f"building the models needs Linux (this is {platform.system()})", "platform_unsupported"
        )
    if fmi_version == "2.0":
        return "linux64" if machine in ("x86_64", "amd64", "aarch64", "arm64") else "linux32"
    arch = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
    return f"{arch}-linux"


def find_compiler() -> str:
    """The C compiler: $CC if set, else gcc on the PATH. Raises FmuError(code="gcc_missing")."""
    wanted = os.environ.get("CC") or "gcc"
    found = shutil.which(wanted)
    if found is None:
        raise _error(
            f"the C compiler {wanted!r} was not found on the PATH; the bundled models are "
            "built from C sources (install gcc, e.g. `apt-get install gcc`, or set CC)",
            "gcc_missing",
        )
    return found


def compile_binary(spec: ModelSpec, fmi_version: str, work_dir: Path) -> Path:
    """Compile the model with the glue of one FMI version into work_dir/<name>.so."""
    compiler = find_compiler()
    (work_dir / "model_vars.h").write_text(generate_header(spec))
    glue = "fmi2_glue.c" if fmi_version == "2.0" else "fmi3_glue.c"
    out = work_dir / f"{spec.name}.so"
    # Relative source paths from models/: the binary does not depend on where the checkout is.
    cmd = [
        compiler,
        *CFLAGS,
        f"-I{work_dir}",
        f"-I{COMMON_DIR.name}",
        f"-I{fmi_headers_dir()}",
        _source_path(spec),
        f"{COMMON_DIR.name}/{glue}",
        "-o",
        str(out),
        "-lm",
    ]
    proc = subprocess.run(cmd, cwd=MODELS_DIR, capture_output=True, text=True)
    if proc.returncode != 0:
        raise _error(
            f"compiling model {spec.name!r} (FMI {fmi_version}) failed:\n{proc.stderr.strip()}",
            "model_build_failed",
        )
    return out


def _source_path(spec: ModelSpec) -> str:
    """The model's C file, relative to models/ for the bundled models (so that the binary does
    not depend on where the checkout is), absolute for a model kept elsewhere."""
    if spec.directory.parent == MODELS_DIR:
        return f"{spec.directory.name}/{spec.source}"
    return str(spec.directory / spec.source)


def _write_zip(target: Path, files: dict[str, bytes]) -> None:
    with zipfile.ZipFile(target, "w") as zf:
        for arcname in sorted(files):
            info = zipfile.ZipInfo(arcname, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            info.create_system = 3  # unix: the same header bytes on every build host
            zf.writestr(info, files[arcname], compresslevel=9)


def build_fmu(spec: ModelSpec, fmi_version: str, out_dir: Path) -> Path:
    """Build one FMU and move it into place atomically. Returns its path."""
    target = out_dir / fmu_filename(spec.name, fmi_version)
    with tempfile.TemporaryDirectory(prefix=f"build-{spec.name}-") as tmp:
        work = Path(tmp)
        binary = compile_binary(spec, fmi_version, work)
        readme = spec.directory / "README.md"
        files = {
            "modelDescription.xml": generate_model_description(spec, fmi_version).encode(),
            f"binaries/{_platform_folder(fmi_version)}/{spec.name}.so": binary.read_bytes(),
        }
        if readme.is_file():
            files["documentation/README.md"] = readme.read_bytes()
        partial = out_dir / f".{target.name}.{os.getpid()}.tmp"
        _write_zip(partial, files)
        os.replace(partial, target)  # readers never see a half-written FMU
    return target


@contextlib.contextmanager
def _build_lock(out_dir: Path) -> Iterator[None]:
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def is_stale(spec: ModelSpec, path: Path) -> bool:
    """True when the FMU is missing or older than any file its build reads."""
    if not path.is_file():
        return True
    built = path.stat().st_mtime
    return any(src.stat().st_mtime > built for src in spec.source_files)


def _spec(name: str) -> ModelSpec:
    try:
        return load_spec(name)
    except KeyError:
        raise _error(
            f"unknown model {name!r}; bundled models: {', '.join(model_names(None))}",
            "model_unknown",
        ) from None


def fmu_path(name: str, *, fmi_version: str = "2.0", out_dir: Path | None = None) -> Path:
    """Path of a bundled model's FMU, built first if missing or older than its sources."""
    spec = _spec(name)
    out = Path(out_dir) if out_dir is not None else BUILD_DIR
    path = out / fmu_filename(name, fmi_version)
    if is_stale(spec, path):
        with _build_lock(out):
            if is_stale(spec, path):  # another process may have built it meanwhile
                build_fmu(spec, fmi_version, out)
    return path


def build(
    names: Iterable[str] | None = None,
    *,
    out_dir: Path | None = None,
    fmi_versions: Iterable[str] = FMI_VERSIONS,
) -> dict[str, Path]:
    """Build every FMU of the given models (default: all, systems and controllers)
    unconditionally.

    Returns file name stem -> path, e.g. {"fopdt": .../fopdt.fmu, "fopdt-fmi3": ...}.
    """
    selected = list(names) if names is not None else model_names(None)
    specs = [_spec(n) for n in selected]
    versions = list(fmi_versions)
    for v in versions:
        fmu_filename("x", v)  # validates the version
    find_compiler()
    out = Path(out_dir) if out_dir is not None else BUILD_DIR
    jobs = [(s, v) for s in specs for v in versions]
    with _build_lock(out), ThreadPoolExecutor(max_workers=2) as pool:
        paths = list(pool.map(lambda job: build_fmu(job[0], job[1], out), jobs))
    return {p.name.removesuffix(".fmu"): p for p in paths}


def list_models(kind: str | None = "system") -> list[dict]:
    """The bundled models of one kind ("system": plants, the default; "controller"; None:
    both): name, title, description, kind, files (FMI version -> file name)."""
    result = []
    for name in model_names(kind):
        spec = load_spec(name)
        result.append(
            {
                "name": spec.name,
                "title": spec.title,
                "description": spec.description,
                "kind": spec.kind,
                "files": {v: fmu_filename(name, v) for v in FMI_VERSIONS},
            }
        )
    return result
