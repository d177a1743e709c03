"""The compiled inner loop: builds loop.c at first use, loads it with ctypes, runs it.

The shared library is compiled with ``gcc -O2 -Wall -Werror -shared -fPIC`` into a cache folder
(``$LOOPCHECK_CACHE_DIR``, default ``~/.cache/loopcheck``) under a name keyed by the hash of the
source, so a changed loop.c builds anew and concurrent processes never see a half-written file
(each compiles to its own temporary name and renames it into place atomically). Without gcc,
:func:`load` returns None after one warning and the caller uses the Python loop.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_size_t, c_void_p
from pathlib import Path

from assessment import environment

SOURCE = Path(__file__).with_name("loop.c")
CFLAGS = ("-O2", "-Wall", "-Werror", "-shared", "-fPIC")

# Reasons of a failed run (enum in loop.c); ABANDONED: stopped early, not a failure.
OK, DO_STEP, SET, GET, NOT_FINITE, TERMINATED, ABANDONED = range(7)
# Running KPIs of the early abandonment (lc_io.kpi).
KPI_CODES = {"iae": 1, "itae": 2, "ise": 3, "itse": 4}


class NativeLoopWarning(UserWarning):
    """The compiled loop is not available; the (slower) Python loop runs instead."""


class Fmu(Structure):
    """lc_fmu: the FMU's instance and the three FMI functions the loop calls."""

    _fields_ = [
        ("fmi_version", c_int),
        ("instance", c_void_p),
        ("do_step", c_void_p),
        ("set_real", c_void_p),
        ("get_real", c_void_p),
    ]


class Pid(Structure):
    """lc_pid: PidCoefficients + PidState of assessment.loop.controllers, and the open-loop flag."""

    _fields_ = [
        ("kp", c_double),
        ("ci", c_double),
        ("ad", c_double),
        ("bd", c_double),
        ("bt", c_double),
        ("u_min", c_double),
        ("u_max", c_double),
        ("sign", c_double),
        ("anti_windup", c_int),
        ("ratio", c_int),
        ("enabled", c_int),
        ("integral", c_double),
        ("derivative", c_double),
        ("y_prev", c_double),
        ("u_hold", c_double),
        ("counter", c_long),
    ]


class Io(Structure):
    """lc_io: step count, time grid, value references and the preallocated arrays (pointers
    as addresses: c_void_p here, typed pointers in loop.c; the same layout); the running KPI
    of the early abandonment (kpi 0: none), its limit, and what the run reached."""

    _fields_ = [
        ("n_steps", c_long),
        ("t0", c_double),
        ("h", c_double),
        ("u_scale", c_double),
        ("n_in", c_size_t),
        ("vr_in", c_void_p),
        ("has_r", c_int),
        ("n_z", c_size_t),
        ("r", c_void_p),
        ("z", c_void_p),
        ("n_out", c_size_t),
        ("vr_out", c_void_p),
        ("y", c_void_p),
        ("u", c_void_p),
        ("extra", c_void_p),
        ("in_buf", c_void_p),
        ("out_buf", c_void_p),
        ("kpi", c_int),
        ("limit", c_double),
        ("running", c_double),
        ("done", c_long),
    ]


class Result(Structure):
    """lc_result: why and where a run stopped."""

    _fields_ = [("reason", c_int), ("status", c_int), ("step", c_long), ("time", c_double)]


_loaded: ctypes.CDLL | None = None
_tried = False


def cache_dir() -> Path:
    """The folder of compiled artefacts: $LOOPCHECK_CACHE_DIR or ~/.cache/loopcheck."""
    return environment.cache_dir()


def library_path(source: Path = SOURCE) -> Path:
    """Where the library of the current ``source`` (default loop.c) lives (keyed by the
    source and the flags)."""
    digest = hashlib.sha256(source.read_bytes() + " ".join(CFLAGS).encode()).hexdigest()[:16]
    name = "loop" if source == SOURCE else source.stem
    return cache_dir() / f"loopcheck-{name}-{digest}.so"


def build(target: Path | None = None, *, source: Path = SOURCE) -> Path:
    """Compile ``source`` (default loop.c) into ``target`` (default :func:`library_path`)
    unless it is there already.

    Raises OSError (gcc missing) or subprocess.CalledProcessError (compile error).
    """
    target = target or library_path(source)
    if target.exists():
        return target
    gcc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("gcc")
    if gcc is None:
        raise FileNotFoundError("gcc not found on PATH")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=target.stem + ".", suffix=".tmp.so", dir=target.parent)
    os.close(fd)
    try:
        subprocess.run(
            [gcc, *CFLAGS, "-o", tmp, str(source), "-lm"],
            check=True,
            capture_output=True,
            text=True,
        )
        os.replace(tmp, target)  # atomic: another process sees the old name or the whole file
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


def load() -> ctypes.CDLL | None:
    """The loaded loop library, or None (with one NativeLoopWarning) if it cannot be built."""
    global _loaded, _tried
    if _loaded is not None or _tried:
        return _loaded
    _tried = True
    try:
        lib = ctypes.CDLL(str(build()))
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", None) or str(exc)
        warnings.warn(
            f"the compiled simulation loop is not available ({detail.strip()}); "
            "using the Python loop, which is about 3-10 times slower",
            NativeLoopWarning,
            stacklevel=2,
        )
        return None
    lib.loopcheck_run.argtypes = [POINTER(Fmu), POINTER(Pid), POINTER(Io), POINTER(Result)]
    lib.loopcheck_run.restype = c_int
    _loaded = lib
    return lib


def _reset_for_tests() -> None:
    """Forget the loaded library so a test can exercise the build and the fallback again."""
    global _loaded, _tried
    _loaded, _tried = None, False
