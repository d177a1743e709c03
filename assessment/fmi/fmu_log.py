"""What FMU instances log: one bounded log per instance, filled by the FMI logger callbacks
(:mod:`assessment.fmi.fmu_fmi2`, :mod:`assessment.fmi.fmu_fmi3`) and read into failure messages.
"""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass

#: FMI status names by value.
STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


def status_name(status: int) -> str:
    """An FMI status by its name (the number when it is none of the standard's)."""
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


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


def new_log(maxlen: int = 100) -> tuple[int, deque[LogMessage]]:
    """A fresh log and its id (what the logger callbacks receive to route a message)."""
    log_id = next(_LOG_IDS)
    log: deque[LogMessage] = deque(maxlen=maxlen)
    _LOGS[log_id] = log
    return log_id, log


def record(log_id: int, status: int, category: bytes | None, message: bytes | None) -> None:
    """Add a message to log ``log_id`` (unknown ids are dropped)."""
    log = _LOGS.get(log_id)
    if log is None:
        return
    label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
    log.append(
        LogMessage(
            status=label,
            category=(category or b"").decode("utf-8", "replace"),
            message=(message or b"").decode("utf-8", "replace").strip(),
        )
    )


def log_text(log: deque[LogMessage], last: int = 5) -> str:
    """The FMU's messages as a clause: its warnings and errors (or if it gave none, whatever
    it logged), the first of them and the last ones, each text once with how often it came
    (the first error is often the cause, the later ones its consequences)."""
    said = [m for m in log if m.message]
    worse = [m for m in said if m.status != "OK"]
    chosen = worse or said
    counts: dict[str, int] = {}
    for m in chosen:
        counts[str(m)] = counts.get(str(m), 0) + 1
    texts = list(counts)  # in order of first appearance
    if len(texts) > last:
        texts = [texts[0], "...", *texts[-(last - 1) :]]
    msgs = [t if counts.get(t, 1) == 1 else f"{t} ({counts[t]} times)" for t in texts]
    return ("; the FMU says: " + " | ".join(msgs)) if msgs else ""


class SolverLog:
    """What the ODE solver of model exchange said, counted instead of printed: how many
    messages, the first and the last with the simulation time (s) they came at."""

    def __init__(self, parent: SolverLog | None = None) -> None:
        self.count = 0
        self.first: tuple[float, str] | None = None
        self.last: tuple[float, str] | None = None
        self.parent = parent  # a longer tally (e.g. of every run of a scenario) it adds to

    def add(self, t: float, message: str) -> None:
        self.count += 1
        entry = (float(t), " ".join(message.split()))
        if self.first is None:
            self.first = entry
        self.last = entry
        if self.parent is not None:
            self.parent.add(t, message)

    def clear(self) -> None:
        self.count, self.first, self.last = 0, None, None

    def summary(self) -> str:
        """The tally as a sentence ("" when the solver said nothing)."""
        if not self.count or self.first is None or self.last is None:
            return ""
        first = f"the first at t = {self.first[0]:.6g} s: {self.first[1]}"
        if self.count == 1:
            return (
                f"the solver (CVode) reported 1 message, at t = {self.first[0]:.6g} s: "
                + (self.first[1])
            )
        return (
            f"the solver (CVode) reported {self.count} messages, {first}; the last at "
            f"t = {self.last[0]:.6g} s: {self.last[1]}"
        )
