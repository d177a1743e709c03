"""What FMU instances log: one bounded log per instance, filled by the FMI logger callbacks
(:mod:`assessment.fmu_fmi2`, :mod:`assessment.fmu_fmi3`) and read into failure messages.
"""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass

#: FMI status names by value.
STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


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
    """The FMU's last messages as a clause: its warnings and errors, or if it gave none,
    whatever it logged last."""
    said = [m for m in log if m.message]
    worse = [m for m in said if m.status != "OK"]
    msgs = [str(m) for m in (worse or said)[-last:]]
    return ("; the FMU says: " + " | ".join(msgs)) if msgs else ""
