"""The typed low layer under :class:`assessment.fmi.fmu.FmuSystem`: one adapter per FMI version
(:class:`assessment.fmi.fmu_fmi2.Fmi2`, :class:`assessment.fmi.fmu_fmi3.Fmi3`) behind the interface
:class:`FmiVersion`, so that the layers above ask "how" once instead of branching on the
version: the fmpy class to load, how to instantiate with our logger, enter initialisation,
the raw C signatures of the array get/set calls and of doStep, the event update of model
exchange and the names of the FMI functions that differ.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from ctypes import c_void_p
from typing import Any

from assessment.config.requirements import FLOAT_TYPES

#: stepper status: an FMI 3 FMU set terminateSimulation
TERMINATED = 100


def address(fn) -> int:
    """The C address of a ctypes function."""
    return ctypes.cast(fn, c_void_p).value


class FmiVersion:
    """What differs between FMI versions, for one loaded FMU; subclasses fill it in.

    ``major`` (2 or 3) and ``prefix`` ("fmi2", "fmi3") name the version; ``flag`` is the C
    type of its Booleans in completedIntegratorStep; ``derivatives`` the name of its
    get-derivatives function.
    """

    major: int
    prefix: str
    flag: type
    derivatives: str

    def fmpy_class(self, kind: str) -> type:
        """fmpy's class for co-simulation ("cs") or model exchange ("me")."""
        raise NotImplementedError

    def instantiate(self, fmu: Any, log_id: int, logging_on: bool) -> None:
        """Instantiate ``fmu`` with a logger that routes its messages to log ``log_id``."""
        raise NotImplementedError

    def before_run(self) -> None:
        """What a run needs first (FMI 2: our logger back in fmpy's process-wide proxy)."""

    def enter_initialization(self, fmu: Any, t0: float) -> None:
        raise NotImplementedError

    def type_suffix(self, t: str) -> str:
        """The suffix of the FMI get/set functions of variable type ``t``."""
        raise NotImplementedError

    def function_name(self, verb: str, t: str) -> str:
        """The C name of the get/set function of type ``t`` ("Get"/"Set")."""
        return f"{self.prefix}{verb}{self.type_suffix(t)}"

    def array_call(self, fn, comp, vr, n: int, values) -> int:
        """A get/set call of n values through its ctypes prototype; the FMI status."""
        raise NotImplementedError

    def fast_array_call(
        self, addr: int, comp, vr, values, size, keep: object = None
    ) -> Callable[[], int]:
        """The same call as a closure over a raw prototype with prebuilt arguments (``keep``:
        what the closure keeps alive, e.g. the buffers the addresses point into)."""
        raise NotImplementedError

    def do_step(self, fn, comp, t: float, h: float) -> int:
        """One doStep through its prototype: the FMI status, or TERMINATED."""
        raise NotImplementedError

    def stepper(self, addr: int, comp) -> Callable[[float, float], int]:
        """step(t, h) -> status (or TERMINATED) over the raw doStep at ``addr``."""
        raise NotImplementedError

    def update_discrete_states(self, fmu: Any) -> tuple:
        """One event update: (needed again, terminate, _, _, next time defined, next time)."""
        raise NotImplementedError

    def needs_completed_step(self, me: Any) -> bool:
        """Whether fmpy's model-exchange description ``me`` asks for completedIntegratorStep."""
        raise NotImplementedError


def set_value(version: FmiVersion, fmu: Any, t: str, vr: list[int], value: Any) -> bool:
    """Set one variable of type ``t`` through fmpy's typed setter; False for a type that has
    none (Binary, Clock)."""
    if not (
        t in FLOAT_TYPES
        or t in ("Float32", "Boolean", "String", "Integer", "Enumeration")
        or t.startswith(("Int", "UInt"))
    ):
        return False
    if t in FLOAT_TYPES or t == "Float32":
        value = float(value)
    else:
        value = bool(value) if t == "Boolean" else str(value) if t == "String" else int(value)
    getattr(fmu, f"set{version.type_suffix(t)}")(vr, [value])
    return True
