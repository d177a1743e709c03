"""The CLI's worker processes: forked once, each fed through its own pipe, so that the caller
chooses which worker runs a call.

Scenarios go out one at a time to whichever worker is free (``run_each``); the summary's
re-simulations go back to the worker that prepared their scenario (``map_by_key``), which keeps
its prepared scenarios (``pipeline.prepare``) and would otherwise prepare them again. Results do
not depend on the number of workers: only where a call runs does.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from multiprocessing.connection import wait

from assessment.loop.sandbox import POLL_S, Limits, Sandbox, SandboxError


class Workers:
    """Worker processes, each fed through its own pipe, so that the caller picks the worker.

    Each worker is a :class:`~assessment.loop.sandbox.Sandbox`: a scenario that crashes it, hangs
    or exceeds a limit ends with that reason and a fresh process takes the worker's place.

    A process keeps the scenarios it prepared (``pipeline.prepare``); the suggestion's polish
    and verification re-simulate every scenario a dozen times, so each re-simulation goes to
    the process that ran the scenario instead of to whichever is free, which would prepare it
    once more. ``owner`` maps a scenario's key (its parameters as JSON) to that process.
    """

    def __init__(self, n: int, limits: Limits | None = None) -> None:
        # fork: the workers inherit the imported engine (no re-import per process); the parent
        # has loaded no FMU binary yet, and each child opens its own instance.
        self._boxes = [Sandbox(limits) for _ in range(n)]
        for box in self._boxes:
            box.start()
        self.owner: dict[str, int] = {}

    def __len__(self) -> int:
        return len(self._boxes)

    def _ended(self, workers: Iterable[int]) -> Iterator[tuple[int, list | None, Exception | None]]:
        """(worker, results, error) of each of ``workers`` as its call ends: by a reply, by the
        error it raised, or by a SandboxError when it crashed, hung or exceeded a limit."""
        pending = set(workers)
        while pending:
            conns = {self._boxes[w].conn: w for w in pending}
            ready = {conns[c] for c in wait(list(conns), timeout=POLL_S)}
            for w in sorted(pending - ready):
                error = self._boxes[w].check()
                if error is not None:
                    pending.discard(w)
                    yield w, None, error
            for w in sorted(ready):
                pending.discard(w)
                try:
                    yield w, self._boxes[w].receive(), None
                except Exception as exc:  # noqa: BLE001 - the caller decides
                    yield w, None, exc

    def run_each(
        self,
        fn: Callable,
        calls: Sequence[tuple],
        keys: Sequence[str],
        *,
        on_failure: Callable[[tuple, SandboxError], object] | None = None,
    ) -> Iterator:
        """``fn(*call)`` for every call, in the order given, one at a time on whichever worker
        is free; yields the results as they come. Remembers which worker ran which key.

        A call whose process crashed, hung or exceeded a limit yields ``on_failure(call,
        error)`` (without it the SandboxError is raised); any other error is raised."""
        todo = iter(range(len(calls)))
        running: dict[int, int] = {}  # worker -> the call it runs

        def feed(worker: int) -> None:
            i = next(todo, None)
            if i is not None:
                running[worker] = i
                self._boxes[worker].submit(fn, [calls[i]])

        for worker in range(len(self)):
            feed(worker)
        while running:
            worker, results, error = next(self._ended(list(running)))
            i = running.pop(worker)
            if error is None:
                feed(worker)  # before handing the result on: the worker starts meanwhile
                self.owner[keys[i]] = worker
                yield results[0]
            elif isinstance(error, SandboxError) and on_failure is not None:
                feed(worker)
                yield on_failure(calls[i], error)
            else:
                self._drain(running)
                raise error

    def _drain(self, workers: Iterable[int]) -> None:
        """Wait for the replies still due and drop them, so the next call reads its own."""
        for _ in self._ended(list(workers)):
            pass

    def map_by_key(self, fn: Callable, *iterables: Sequence, key: int = 1) -> list:
        """``list(map(fn, *iterables))``, one batch per worker: an item goes to the worker that
        owns its key (``iterables[key]``) while that worker has less than its fair share, the
        rest to the least loaded workers, which own them from then on."""
        calls = list(zip(*iterables, strict=True))
        fair = -(-len(calls) // len(self))
        batches: list[list[int]] = [[] for _ in range(len(self))]
        homeless = []
        for i, call in enumerate(calls):
            worker = self.owner.get(call[key])
            if worker is not None and len(batches[worker]) < fair:
                batches[worker].append(i)
            else:
                homeless.append(i)
        for i in homeless:
            worker = min(range(len(self)), key=lambda w: len(batches[w]))
            batches[worker].append(i)
            self.owner[calls[i][key]] = worker
        busy = [w for w, batch in enumerate(batches) if batch]
        for worker in busy:
            self._boxes[worker].submit(fn, [calls[i] for i in batches[worker]])
        out: list = [None] * len(calls)
        errors = []
        for worker, results, error in self._ended(busy):
            if error is not None:
                errors.append(error)
                continue
            for i, result in zip(batches[worker], results, strict=True):
                out[i] = result
        if errors:
            raise errors[0]
        return out

    def close(self) -> None:
        for box in self._boxes:
            box.close()


@contextlib.contextmanager
def pool(workers: int, limits: Limits | None = None) -> Iterator[Workers]:
    """``workers`` (at least one) sandboxed worker processes, closed on exit."""
    pool = Workers(max(1, workers), limits)
    try:
        yield pool
    finally:
        pool.close()
