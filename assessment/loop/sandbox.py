"""Supervised child processes for simulations of untrusted FMU code.

An FMU is native code from somewhere else: it may crash (SIGSEGV), hang in doStep, or allocate
memory without end. Every simulation of the CLI and of the web workers runs in a
:class:`Sandbox`, a child process forked once and fed calls through a pipe, under

- a memory limit: ``RLIMIT_AS`` of the child is its address space at the fork plus the limit,
  and the parent kills a child whose resident memory grows past the limit;
- a CPU-time limit per call (``RLIMIT_CPU``, raised before each call to the time used so far
  plus the limit; the kernel ends the child with SIGXCPU);
- a progress watchdog: every doStep passes through a guard (``native/guard.c``) that counts it
  and records its communication point in memory shared with the parent; no step for
  ``stall_s`` seconds is a hang and the parent kills the child;
- no network where the kernel allows it (a network namespace of its own), no core dumps, and
  the child dies with its parent (``PR_SET_PDEATHSIG``).

A call that ends so raises :class:`SandboxError` with the reason, e.g. "the FMU crashed with
SIGSEGV in fmi2DoStep at t = 1234 s"; the child is gone, and the next call forks a fresh one.
The caller marks that scenario failed and carries on. The limits come from the environment
(:meth:`Limits.from_env`).
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import math
import mmap
import os
import resource
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, Pipe, wait
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from assessment import environment
from assessment.errors import LoopcheckError
from assessment.loop import native

GUARD_SOURCE = Path(__file__).with_name("native") / "guard.c"
_PAGE = os.sysconf("SC_PAGE_SIZE")
_PR_SET_PDEATHSIG = 1
#: How often the parent looks at a busy child (s).
POLL_S = 0.1


class SandboxError(LoopcheckError):
    """A sandboxed call that crashed, hung or exceeded a limit; ``code`` says which:
    fmu_crashed, fmu_hung, fmu_memory, fmu_cpu."""

    code = "fmu_crashed"


class Cancelled(Exception):
    """The caller's ``should_stop`` asked to stop; the child was killed."""


@dataclass(frozen=True)
class Limits:
    """stall_s: no doStep for this long (s) is a hang; memory_mb: memory the child may add
    to what it inherits (MB); cpu_s: CPU time of one call (s); network: the child keeps the
    network (a live session's loop talks to its channel's server itself)."""

    stall_s: float = 60.0
    memory_mb: float = 2048.0
    cpu_s: float = 3600.0
    network: bool = False

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None) -> Limits:
        """From LOOPCHECK_SANDBOX_STALL_S, LOOPCHECK_SANDBOX_MEMORY_MB and
        LOOPCHECK_SANDBOX_CPU_S; an unset variable keeps the default."""
        return cls(**environment.sandbox_limits(env))


# --------------------------------------------------------------------------- in the child

_SLOTS: ctypes.Array | None = None  # shared with the parent, in a sandboxed process only
_GUARD: ctypes.CDLL | None = None
_CONN: Connection | None = None  # the pipe to the parent, in a sandboxed process only


def _guard_library() -> ctypes.CDLL | None:
    """guard.c compiled and loaded (None without gcc: then steps are not counted)."""
    global _GUARD
    if _GUARD is None:
        try:
            lib = ctypes.CDLL(str(native.build(source=GUARD_SOURCE)))
        except (OSError, Exception):  # noqa: BLE001 - no compiler: the Python beats remain
            return None
        lib.lc_guard_attach.argtypes = [ctypes.c_void_p]
        lib.lc_guard_register.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.lc_guard_register.restype = ctypes.c_int
        _GUARD = lib
    return _GUARD


def active() -> bool:
    """True in a sandboxed process."""
    return _SLOTS is not None


def beat(t: float | None = None) -> None:
    """Progress of Python code (the Python loop, model exchange steps) at time ``t`` (s);
    nothing outside a sandbox."""
    slots = _SLOTS
    if slots is not None:
        if t is not None:
            slots[0] = t
        slots[1] += 1


def report(message: Any) -> None:
    """Send ``message`` (picklable) to the parent while a call runs: the ``on_report`` of
    :meth:`Sandbox.call` gets it there (e.g. a calibration's progress). It counts as progress.
    Outside a sandbox nothing happens."""
    conn = _CONN
    if conn is not None:
        beat()
        conn.send(("report", message))


def guard_step(instance: int, address: int, *, fmi3: bool) -> int:
    """The address to call for doStep of FMU ``instance`` whose own doStep is at ``address``:
    the counting guard in a sandboxed process, ``address`` itself elsewhere."""
    lib = _GUARD
    if _SLOTS is None or lib is None or lib.lc_guard_register(instance, address) != 0:
        return address
    fn = lib.lc_guard_do_step3 if fmi3 else lib.lc_guard_do_step2
    return ctypes.cast(fn, ctypes.c_void_p).value


def _set_limits(limits: Limits) -> None:
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    space = _status_kb(os.getpid(), "VmSize") * 1024 + int(limits.memory_mb * 2**20)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard == resource.RLIM_INFINITY or space < hard:
        resource.setrlimit(resource.RLIMIT_AS, (space, space))


def _limit_cpu(cpu_s: float) -> None:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    soft = math.ceil(usage.ru_utime + usage.ru_stime + cpu_s)
    _, hard = resource.getrlimit(resource.RLIMIT_CPU)
    if hard == resource.RLIM_INFINITY or soft < hard:
        resource.setrlimit(resource.RLIMIT_CPU, (soft, hard))


_CLONE_NEWNET, _CLONE_NEWUSER = 0x40000000, 0x10000000


def _no_network() -> bool:
    """Move this process into a network namespace of its own (no interface but a loopback
    that is down), so FMU code reaches no host; True when that worked. Needs CAP_SYS_ADMIN
    or unprivileged user namespaces; without either the child keeps the network."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return False
    for flags in (_CLONE_NEWNET, _CLONE_NEWUSER | _CLONE_NEWNET):
        if libc.unshare(flags) == 0:
            return True
    return False


def _die_with_parent() -> None:
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def _one_thread() -> None:
    """One thread in the BLAS and OpenMP pools of this child, for the libraries it loads
    itself (they read the environment); those loaded already were limited around the fork
    (:meth:`Sandbox.start`)."""
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"


def _child(conn: Connection, slots: ctypes.Array, limits: Limits, parent: int) -> None:
    global _SLOTS, _CONN
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1):
        signal.signal(sig, signal.SIG_DFL)
    faulthandler.disable()  # the parent names the crash; no traceback of the caller's frames
    _die_with_parent()
    if os.getppid() != parent:
        return
    _one_thread()
    _set_limits(limits)
    if not limits.network:
        _no_network()
    _SLOTS, _CONN = slots, conn
    lib = _guard_library()
    if lib is not None:
        lib.lc_guard_attach(ctypes.addressof(slots))
    _serve(conn, slots, limits)


def _serve(conn: Connection, slots: ctypes.Array, limits: Limits) -> None:
    """Run the jobs that come through the pipe until it closes or None comes."""
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        fn, calls = job
        slots[0], slots[2] = math.nan, 0.0
        _limit_cpu(limits.cpu_s)
        try:
            conn.send(_run_job(fn, calls))
        except OSError:
            return
        except Exception as exc:  # noqa: BLE001 - e.g. an error that does not pickle
            conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))


def _run_job(fn: Callable, calls: Sequence[tuple]) -> tuple[str, Any]:
    """The reply to one job: ("ok", its results), ("memory", None) or ("error", exception)."""
    try:
        return ("ok", [fn(*call) for call in calls])
    except MemoryError:
        return ("memory", None)
    except Exception as exc:  # noqa: BLE001 - the parent raises it
        return ("error", exc)


# --------------------------------------------------------------------------- in the parent


def _status_kb(pid: int, field: str) -> int:
    """A field of /proc/<pid>/status in kB (0 when the process or the field is gone)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


def _rss(pid: int) -> int:
    """Resident memory of a process (bytes; 0 when it is gone)."""
    try:
        with open(f"/proc/{pid}/statm", encoding="ascii") as fh:
            return int(fh.read().split()[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        return 0


def _prepare() -> None:
    """Compile and load the loop and the guard before forking, so no child compiles them."""
    native.load()
    _guard_library()


class Sandbox:
    """One supervised child process; :meth:`call` runs a function in it.

    For pools, the pieces of a call are public: :meth:`submit`, the pipe :attr:`conn` to wait
    on, :meth:`check` while it runs, :meth:`receive` when the pipe is ready.
    """

    def __init__(self, limits: Limits | None = None) -> None:
        self.limits = limits or Limits.from_env()
        self.pid: int | None = None
        self.conn: Connection | None = None
        self._slots: ctypes.Array | None = None
        self._mm: mmap.mmap | None = None
        self._base_rss = 0
        self._steps = 0.0
        self._moved = 0.0

    @property
    def alive(self) -> bool:
        return self.pid is not None

    def start(self) -> None:
        _prepare()
        self._mm = mmap.mmap(-1, mmap.PAGESIZE)  # anonymous and shared with the child
        self._slots = (ctypes.c_double * 4).from_buffer(self._mm)
        here, there = Pipe()
        parent = os.getpid()
        self._base_rss = _rss(parent)
        # One thread in the BLAS and OpenMP pools of the child. The workers are the
        # parallelism: one child per core, each running its simulations in turn; NumPy's
        # OpenBLAS would otherwise run a pool of one thread per core in every child for a KPI's
        # vector products and spin it against the other children (48 operating points of the
        # pump loop: 1.87 s and 3.50 s of CPU in one process with the pool, 1.33 s and 1.33 s
        # without). The pools are set here, in the parent, and the child inherits their sizes:
        # threadpoolctl's calls into the libraries are not safe in a child forked from a
        # process with other threads (a Celery worker's lease thread), so the child makes none
        # and the parent's sizes come back as the block ends.
        with threadpool_limits(limits=1):
            pid = os.fork()
            if pid == 0:  # the child: never returns into the caller's code (nor the block)
                code = 0
                try:
                    here.close()
                    _child(there, self._slots, self.limits, parent)
                except BaseException:  # noqa: BLE001 - the exit code tells the parent
                    code = 1
                os._exit(code)
        there.close()
        self.pid, self.conn = pid, here

    def submit(self, fn: Callable, calls: Sequence[tuple]) -> None:
        """Send ``fn(*call)`` for every call; starts a child if there is none."""
        if not self.alive:
            self.start()
        assert self.conn is not None and self._slots is not None
        self._steps, self._moved = self._slots[1], time.monotonic()
        try:
            self.conn.send((fn, list(calls)))
        except OSError:
            pass  # the child is gone: receive() says why

    def check(self) -> SandboxError | None:
        """While a call runs: the error if it hangs or holds too much memory (the child is
        then killed), else None."""
        if self._slots is None or self.pid is None:
            return None
        steps, now = self._slots[1], time.monotonic()
        if steps != self._steps:
            self._steps, self._moved = steps, now
        elif now - self._moved > self.limits.stall_s:
            where = self._where()
            self.kill()
            return SandboxError(
                f"no progress for {self.limits.stall_s:g} s{where}: the FMU hangs",
                code="fmu_hung",
            )
        if _rss(self.pid) - self._base_rss > self.limits.memory_mb * 2**20:
            return self._memory_error(kill=True)
        return None

    def _next(self) -> tuple[str, Any]:
        """The child's next message; SandboxError when it died."""
        assert self.conn is not None
        try:
            return self.conn.recv()
        except (EOFError, OSError):
            raise self._death() from None

    def _reply(self, status: str, value: Any) -> list:
        if status == "ok":
            return value
        if status == "memory":
            raise self._memory_error(kill=True)
        raise value

    def receive(self) -> list:
        """The results of the call submitted; raises SandboxError when the child died of
        it, or the exception the call raised (reports on the way are dropped)."""
        status, value = self._next()
        while status == "report":
            status, value = self._next()
        return self._reply(status, value)

    def call(
        self,
        fn: Callable,
        *args: Any,
        should_stop: Callable[[], bool] | None = None,
        on_report: Callable[[Any], None] | None = None,
    ):
        """``fn(*args)`` in the child. ``should_stop``, asked every 2 s, kills the child and
        raises Cancelled when it returns true. ``on_report`` gets each :func:`report` of the
        call, here in the parent; what it raises kills the child and ends the call."""
        self.submit(fn, [args])
        asked = time.monotonic()
        try:
            while True:
                assert self.conn is not None
                if wait([self.conn], timeout=POLL_S):
                    status, value = self._next()
                    if status != "report":
                        break
                    if on_report is not None:
                        on_report(value)
                    continue
                error = self.check()
                if error is not None:
                    raise error
                if should_stop is not None and time.monotonic() - asked > 2.0:
                    asked = time.monotonic()
                    if should_stop():
                        raise Cancelled()
        except BaseException:
            # Cancelled, over a limit, or interrupted (a task's time limit): never leave the
            # abandoned call running.
            self.kill()
            raise
        return self._reply(status, value)[0]

    def map(self, fn: Callable, *iterables: Sequence) -> list:
        """``list(map(fn, *iterables))`` in the child (the summary's re-simulations)."""
        return self.call(_map, fn, [list(it) for it in iterables])

    def _where(self) -> str:
        """' in fmi2DoStep at t = 12 s' while an FMU's doStep runs, ' after t = 12 s' after
        one returned, '' before any."""
        if self._slots is None:
            return ""
        t, version = self._slots[0], int(self._slots[2])
        if not math.isfinite(t):
            return ""
        if version:
            return f" in fmi{version}DoStep at t = {t:g} s"
        return f" after the step at t = {t:g} s"

    def _memory_error(self, *, kill: bool) -> SandboxError:
        where = self._where()
        if kill:
            self.kill()
        return SandboxError(
            f"the FMU exceeded the memory limit of {self.limits.memory_mb:g} MB{where}",
            code="fmu_memory",
        )

    def _death(self) -> SandboxError:
        """Why the child ended (it closed the pipe), after reaping it."""
        where = self._where()
        status, peak_kb = self._reap()
        grew = peak_kb * 1024 - self._base_rss
        if grew > 0.8 * self.limits.memory_mb * 2**20:
            return SandboxError(
                f"the FMU exceeded the memory limit of {self.limits.memory_mb:g} MB{where}",
                code="fmu_memory",
            )
        if status is not None and os.WIFSIGNALED(status):
            sig = os.WTERMSIG(status)
            if sig == signal.SIGXCPU:
                return SandboxError(
                    f"the FMU used more than the CPU time limit of {self.limits.cpu_s:g} s{where}",
                    code="fmu_cpu",
                )
            name = signal.Signals(sig).name if sig in signal.valid_signals() else str(sig)
            return SandboxError(f"the FMU crashed with {name}{where}", code="fmu_crashed")
        code = os.WEXITSTATUS(status) if status is not None else "unknown"
        return SandboxError(
            f"the simulation process exited with code {code}{where}", code="fmu_crashed"
        )

    def _reap(self) -> tuple[int | None, int]:
        """Wait for the child; (its wait status, its peak resident memory in kB)."""
        pid, self.pid = self.pid, None
        if self.conn is not None:
            self.conn.close()
            self.conn = None
        if pid is None:
            return None, 0
        try:
            _, status, usage = os.wait4(pid, 0)
        except ChildProcessError:
            return None, 0
        return status, usage.ru_maxrss

    def kill(self) -> None:
        """End the child at once (SIGKILL) and reap it."""
        if self.pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
        self._reap()

    def close(self, timeout: float = 5.0) -> None:
        """Ask the child to exit; kill it after ``timeout`` seconds."""
        if self.pid is None:
            return
        with contextlib.suppress(OSError):
            assert self.conn is not None
            self.conn.send(None)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            pid, _ = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.pid = None
                if self.conn is not None:
                    self.conn.close()
                    self.conn = None
                return
            time.sleep(0.02)
        self.kill()


_SHARED: dict[int, Sandbox] = {}


def shared() -> Sandbox:
    """This process's sandbox, kept across calls (a forked process gets its own): a worker's
    simulations share one supervised child and its prepared scenarios."""
    box = _SHARED.get(os.getpid())
    if box is None:
        box = _SHARED[os.getpid()] = Sandbox()
    return box


def close_shared() -> None:
    """End this process's sandbox, if it has one, and reap it: a worker process that exits
    leaves no simulation process behind (the child's parent-death signal alone leaves it to
    whoever reaps orphans)."""
    box = _SHARED.pop(os.getpid(), None)
    if box is not None:
        box.close(timeout=2.0)


def _map(fn: Callable, iterables: list[list]) -> list:
    return list(map(fn, *iterables))
