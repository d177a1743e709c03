"""The CLI's worker processes: forked once, each fed through its own pipe, so that the caller
chooses which worker runs a call.

Scenarios go out one at a time to whichever worker is free (``run_each``); the summary's
re-simulations go back to the worker that prepared their scenario (``map_by_key``), which keeps
its prepared scenarios (``pipeline.prepare``) and would otherwise prepare them again. Results do
not depend on the number of workers: only where a call runs does.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from collections.abc import Callable, Iterable, Iterator, Sequence
from multiprocessing.connection import Connection, wait


class Workers:
    """Worker processes, each fed through its own pipe, so that the caller picks the worker.

    A process keeps the scenarios it prepared (``pipeline.prepare``); the suggestion's polish
    and verification re-simulate every scenario a dozen times, so each re-simulation goes to
    the process that ran the scenario instead of to whichever is free, which would prepare it
    once more. ``owner`` maps a scenario's key (its parameters as JSON) to that process.
    """

    def __init__(self, n: int) -> None:
        # fork: the workers inherit the imported engine (no re-import per process); the parent
        # has loaded no FMU binary yet, and each child opens its own instance.
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        ctx = multiprocessing.get_context(method)
        self._conns: list[Connection] = []
        self._procs: list[multiprocessing.process.BaseProcess] = []
        for _ in range(n):
            here, there = ctx.Pipe()
            proc = ctx.Process(target=serve, args=(there,), daemon=True)
            proc.start()
            there.close()
            self._conns.append(here)
            self._procs.append(proc)
        self.owner: dict[str, int] = {}

    def __len__(self) -> int:
        return len(self._procs)

    def _send(self, worker: int, fn: Callable, calls: list[tuple]) -> None:
        # A worker that died cannot take it: the reply it never sends says so (_receive).
        with contextlib.suppress(OSError):
            self._conns[worker].send((fn, calls))

    def _receive(self, worker: int) -> tuple[list | None, BaseException | None]:
        """A worker's reply: (results, None) or (None, the error it raised or died of)."""
        try:
            status, value = self._conns[worker].recv()
        except EOFError:
            proc = self._procs[worker]
            proc.join(1.0)
            died = RuntimeError(
                f"a worker process died (pid {proc.pid}, exit code {proc.exitcode})"
            )
            return None, died
        return (value, None) if status == "ok" else (None, value)

    def _drain(self, workers: Iterable[int]) -> None:
        """Read and drop the replies still due, so the next call reads its own."""
        for worker in workers:
            self._receive(worker)

    def run_each(self, fn: Callable, calls: Sequence[tuple], keys: Sequence[str]) -> Iterator:
        """``fn(*call)`` for every call, in the order given, one at a time on whichever worker
        is free; yields the results as they come. Remembers which worker ran which key."""
        todo = iter(range(len(calls)))
        running: dict[int, int] = {}  # worker -> the call it runs

        def feed(worker: int) -> None:
            i = next(todo, None)
            if i is not None:
                running[worker] = i
                self._send(worker, fn, [calls[i]])

        for worker in range(len(self)):
            feed(worker)
        while running:
            for conn in wait([self._conns[w] for w in running]):
                worker = self._conns.index(conn)
                i = running.pop(worker)
                feed(worker)  # before reading the reply: the worker starts while it is unpickled
                results, error = self._receive(worker)
                if error is not None:
                    self._drain(running)
                    raise error
                self.owner[keys[i]] = worker
                yield results[0]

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
            self._send(worker, fn, [calls[i] for i in batches[worker]])
        out: list = [None] * len(calls)
        errors = []
        for worker in busy:
            results, error = self._receive(worker)
            if error is not None:
                errors.append(error)
                continue
            for i, result in zip(batches[worker], results, strict=True):
                out[i] = result
        if errors:
            raise errors[0]
        return out

    def close(self) -> None:
        for conn in self._conns:
            with contextlib.suppress(OSError):
                conn.send(None)
            conn.close()
        for proc in self._procs:
            proc.join(5.0)
            if proc.is_alive():
                proc.terminate()


def serve(conn: Connection) -> None:
    """A worker's loop: run the batches it is sent, reply with the results or the error."""
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        fn, calls = job
        try:
            reply = ("ok", [fn(*call) for call in calls])
        except Exception as exc:  # noqa: BLE001 - the parent raises it
            reply = ("error", exc)
        try:
            conn.send(reply)
        except OSError:  # the parent has gone
            return
        except Exception as exc:  # noqa: BLE001 - e.g. an error that does not pickle
            conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))


@contextlib.contextmanager
def pool(workers: int) -> Iterator[Workers | None]:
    if workers <= 1:
        yield None
        return
    pool = Workers(workers)
    try:
        yield pool
    finally:
        pool.close()
