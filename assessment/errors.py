"""Errors that users cause, with a stable code and a message that names the field or variable."""

from __future__ import annotations

from dataclasses import dataclass


class LoopcheckError(Exception):
    """Base of every error the project raises on purpose.

    ``code`` is stable (tests, the API and the UI key on it); ``message`` is a sentence a person
    understands; ``pointer`` is the JSON pointer of the config field concerned, if any.
    """

    code = "loopcheck_error"

    def __init__(self, message: str, *, code: str | None = None, pointer: str | None = None):
        super().__init__(message)
        self.message = message
        if code is not None:
            self.code = code
        self.pointer = pointer

    def to_dict(self) -> dict:
        return {"code": self.code, "message": self.message, "pointer": self.pointer}

    def __str__(self) -> str:
        return f"{self.pointer}: {self.message}" if self.pointer else self.message


@dataclass(frozen=True)
class ConfigIssue:
    """One problem of a config: where (JSON pointer) and what."""

    pointer: str
    message: str

    def to_dict(self) -> dict:
        return {"pointer": self.pointer, "message": self.message}


class ConfigError(LoopcheckError):
    """A config that cannot be used; ``issues`` holds every problem found, not just the first."""

    code = "config_invalid"

    def __init__(self, issues: list[ConfigIssue]):
        self.issues = list(issues)
        text = "; ".join(f"{i.pointer or '/'}: {i.message}" for i in self.issues)
        super().__init__(text, pointer=self.issues[0].pointer if self.issues else None)

    def to_dict(self) -> dict:
        return {
            "code": self.code,
            "message": self.message,
            "issues": [i.to_dict() for i in self.issues],
        }

    def __str__(self) -> str:
        return self.message  # it names every pointer already


class FmuError(LoopcheckError):
    """An FMU that cannot be opened, loaded or used (missing file, not a zip, no binary, ...)."""

    code = "fmu_error"


class SimulationError(LoopcheckError):
    """A simulation that failed; the message carries the FMU's own words where it gave any."""

    code = "simulation_failed"


class SettingError(LoopcheckError, ValueError):
    """An environment variable of the engine whose value is not of its type; the message names
    the variable and the value."""

    code = "setting_invalid"
