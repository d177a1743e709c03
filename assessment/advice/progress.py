"""Progress of the summary: which stage runs (the robust search, the holdout, the falsification,
a refinement) and how many of its runs are done, reported as the runs come back.

The summary sends its runs as batches through a ``map_fn``; :class:`TrackedMap` wraps one and
calls ``report(Progress)`` after each batch. Stages are named by the code that sends the batches
(``stage(map_fn, name, total, chunk=)``); a stage with a ``chunk`` has its batches cut into
chunks of that many calls (a batch of 50 holdout points reports 16, 32, 48, 50 of 50), the
others report once a batch (the robust search's batch is one set on every scenario, which
cutting would serialise). A map_fn that is not a TrackedMap ignores stages. Results and their
order do not depend on the chunking.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field


@dataclass
class Progress:
    """One report: the stage, runs done of ``total`` (None: not known in advance), seconds
    since the stage began and since the summary began."""

    stage: str
    done: int
    total: int | None
    stage_s: float
    elapsed_s: float

    def text(self) -> str:
        """'suggestion: holdout 23 of 50' or 'suggestion: search, 120 runs'."""
        if self.total:
            return f"suggestion: {self.stage} {self.done} of {self.total}"
        return f"suggestion: {self.stage}, {self.done} runs"

    def stage_left_s(self) -> float | None:
        """Seconds the stage still needs at its pace so far (None when not known)."""
        if not self.total or self.done <= 0:
            return None
        return self.stage_s / self.done * max(0, self.total - self.done)

    def to_dict(self) -> dict:
        return {
            "stage": self.stage,
            "done": self.done,
            "total": self.total,
            "text": self.text(),
            "stage_s": round(self.stage_s, 1),
            "elapsed_s": round(self.elapsed_s, 1),
            "stage_left_s": None if self.stage_left_s() is None else round(self.stage_left_s(), 1),
        }


@dataclass
class TrackedMap:
    """A map_fn that reports its progress (module docstring)."""

    inner: Callable
    report: Callable[[Progress], None]
    _chunk: int | None = None
    _stage: str = "cross-check"
    _total: int | None = None
    _done: int = 0
    _began: float = field(default_factory=time.monotonic)
    _stage_began: float = field(default_factory=time.monotonic)
    #: Seconds spent in each stage so far (a nested stage's time is its own, not its parent's).
    seconds: dict[str, float] = field(default_factory=dict)
    _mark: float = field(default_factory=time.monotonic)
    _woken: bool = False

    def _wake(self) -> None:
        """The summary's clocks start at its first batch or stage, not when the map was made
        (the command line makes it before the scenarios run)."""
        if not self._woken:
            self._woken = True
            self._began = self._stage_began = self._mark = time.monotonic()

    def __call__(self, fn: Callable, *iterables: Sequence) -> list:
        self._wake()
        calls = [list(it) for it in iterables]
        n = len(calls[0]) if calls else 0
        out: list = []
        size = self._chunk or max(1, n)
        for lo in range(0, n, size):
            part = [it[lo : lo + size] for it in calls]
            out += list(self.inner(fn, *part))
            self._done += len(part[0])
            self.report(self.now())
        return out

    def now(self) -> Progress:
        t = time.monotonic()
        return Progress(
            self._stage, self._done, self._total, t - self._stage_began, t - self._began
        )

    def _clock(self) -> None:
        """Add the time since the last change of stage to the stage that ran."""
        now = time.monotonic()
        self.seconds[self._stage] = self.seconds.get(self._stage, 0.0) + now - self._mark
        self._mark = now

    def begin(self, name: str, total: int | None, chunk: int | None = None) -> None:
        self._wake()
        self._clock()
        self._stage, self._total, self._done, self._chunk = name, total, 0, chunk
        self._stage_began = time.monotonic()
        self.report(self.now())


@contextlib.contextmanager
def stage(
    map_fn: Callable | None, name: str, total: int | None = None, *, chunk: int | None = None
) -> Iterator[None]:
    """Name the stage whose batches ``map_fn`` sends next (a no-op unless it tracks)."""
    if isinstance(map_fn, TrackedMap):
        keys = ("_stage", "_total", "_done", "_stage_began", "_chunk")
        before = {k: getattr(map_fn, k) for k in keys}
        map_fn.begin(name, total, chunk)
        try:
            yield
        finally:
            map_fn._clock()
            for k, v in before.items():
                setattr(map_fn, k, v)
    else:
        yield
