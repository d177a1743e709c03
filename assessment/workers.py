"""The CLI's worker processes: forked once, each fed through its own pipe, so that the caller
chooses which worker runs a call.

Scenarios go out one at a time to whichever worker is free (``run_each``); the summary's
re-simulations go back to the worker that prepared their scenario (``map_by_key``), which keeps
its prepared scenarios (``pipeline.prepare``) and would otherwise prepare them again, and the
operating points no worker has prepared go one at a time to whichever is free. Results do not
depend on the number of workers: only where a call runs does.
"""

from __future__ import annotations

import contextlib
from collections import deque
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
        """``list(map(fn, *iterables))``: an item goes to the worker that owns its key
        (``iterables[key]``) while that worker has less than its fair share, the rest of the
        owned items to the least loaded workers, which own them from then on, so where an owned
        item runs depends on the number of workers only (a scenario prepared again elsewhere
        starts from its saved output: the same run to rounding, not to the bit).

        Items whose key no worker owns yet (an operating point of the holdout or the
        falsification, prepared from scratch wherever it runs) are handed out one at a time to
        whichever worker is free once its own batch is done, which then owns them: points cost
        from two open-loop runs (one the plant cannot hold) to eight and a long closed-loop
        run, so equal counts per worker are not equal work."""
        calls = list(zip(*iterables, strict=True))
        batches, new = self._batches([call[key] for call in calls])
        queue = deque(new)
        running: dict[int, list[int]] = {}

        def feed(worker: int) -> None:
            job, batches[worker] = batches[worker], []
            if not job and queue:
                job = [queue.popleft()]
                self.owner[calls[job[0]][key]] = worker
            if job:
                running[worker] = job
                self._boxes[worker].submit(fn, [calls[i] for i in job])

        for worker in range(len(self)):
            feed(worker)
        out: list = [None] * len(calls)
        errors = []
        while running:
            worker, results, error = next(self._ended(list(running)))
            job = running.pop(worker)
            if error is not None:
                errors.append(error)
                queue.clear()  # the call fails: what is not sent yet is not run
                continue
            for i, result in zip(job, results, strict=True):
                out[i] = result
            feed(worker)
        if errors:
            raise errors[0]
        return out

    def _batches(self, keys: Sequence[str]) -> tuple[list[list[int]], list[int]]:
        """(each worker's batch of the owned items, the items no worker owns) by index, as
        ``map_by_key`` says; with one worker, every item is in its batch."""
        n = len(self)
        fair = -(-len(keys) // n)
        batches: list[list[int]] = [[] for _ in range(n)]
        moved, new = [], []
        for i, k in enumerate(keys):
            worker = self.owner.get(k)
            if worker is None:
                new.append(i)
            elif len(batches[worker]) < fair:
                batches[worker].append(i)
            else:
                moved.append(i)
        if n == 1:  # nothing to balance: one batch, one round trip
            moved, new = moved + new, []
        for i in moved:
            worker = min(range(n), key=lambda w: len(batches[w]))
            batches[worker].append(i)
            self.owner[keys[i]] = worker
        return batches, new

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
