"""Stopping a run from outside and keeping what it did: SIGINT, SIGTERM and a wall-clock time
limit raise :class:`RunStopped` in the main thread while :func:`stoppable` is active, so that
the command line can write the scenarios done with "summary incomplete" instead of losing
them.
"""

from __future__ import annotations

import contextlib
import signal
import time
from collections.abc import Iterator


class RunStopped(BaseException):  # noqa: N818 - a stop, not an error
    """The run was stopped: ``why`` says by what ("SIGINT", "the time limit of 60 s").

    A BaseException, as KeyboardInterrupt is: the signal raises it wherever the main thread
    is, and a handler of ``Exception`` there (a scenario's failure kept as its result, a
    library's fallback) must not take the stop for an error and go on."""

    def __init__(self, why: str):
        super().__init__(why)
        self.why = why


@contextlib.contextmanager
def stoppable(time_limit: float | None = None) -> Iterator[None]:
    """Within: SIGINT and SIGTERM, and ``time_limit`` s of wall-clock time (None: none),
    raise RunStopped; the handlers before are put back on leaving. Main thread only."""

    def on_signal(signum, frame) -> None:
        raise RunStopped(f"stopped by {signal.Signals(signum).name}")

    def on_alarm(signum, frame) -> None:
        raise RunStopped(f"stopped at its time limit of {time_limit:g} s")

    before = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    alarm = signal.signal(signal.SIGALRM, on_alarm) if time_limit else None
    if time_limit:
        signal.setitimer(signal.ITIMER_REAL, float(time_limit))
    try:
        yield
    finally:
        if time_limit:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, alarm)
        for s, handler in before.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """Within: SIGINT and SIGTERM are held off (while the results are written); one that came
    is raised as KeyboardInterrupt on leaving."""
    came: list[int] = []

    def hold(signum, frame) -> None:
        came.append(signum)

    before = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
    if came:
        raise KeyboardInterrupt


class Clock:
    """Seconds since the run began (for progress lines and the stop note)."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def elapsed(self) -> float:
        return time.monotonic() - self.t0
