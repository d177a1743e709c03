"""FMI 2.0 under the interface of :class:`assessment.fmi.fmu_fmi.FmiVersion`.

FMI 2 reports through a logger in a callbacks struct. Its logger is variadic, so fmpy's native
proxy formats the text and calls one Python logger for the whole process; that logger routes a
message to its instance's log by the componentEnvironment, which carries the log's id. Every
callbacks struct handed to an instance stays alive with it: an instance that is replaced after
a fatal error is leaked, never freed (freeing unloads the shared library, and instantiating
again afterwards can crash the process).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from ctypes import byref, c_double, c_int, c_size_t, c_void_p
from typing import Any

from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

from assessment.config.requirements import FLOAT_TYPES
from assessment.fmi.fmu_fmi import FmiVersion
from assessment.fmi.fmu_log import record

_ARRAY = ctypes.CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
_DO_STEP = ctypes.CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)
_LOGGER: Any = None  # the one Python logger of the process (fmpy's proxy keeps one target)


def _logger(env, instance_name, status, category, message) -> None:
    record(env or 0, status, category, message)


def _callbacks(log_id: int) -> fmi2CallbackFunctions:
    """A callbacks struct whose logger routes to log ``log_id`` (kept alive by the caller)."""
    global _LOGGER
    if _LOGGER is None:
        _LOGGER = fmi2CallbackLoggerTYPE(_logger)
    cb = fmi2CallbackFunctions()
    cb.logger = _LOGGER
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = c_void_p(log_id)
    addLoggerProxy(byref(cb))
    return cb


class Fmi2(FmiVersion):
    major, prefix, flag, derivatives = 2, "fmi2", c_int, "fmi2GetDerivatives"

    def __init__(self) -> None:
        self._kept: list[fmi2CallbackFunctions] = []

    def fmpy_class(self, kind: str) -> type:
        return FMU2Slave if kind == "cs" else FMU2Model

    def instantiate(self, fmu: Any, log_id: int, logging_on: bool) -> None:
        callbacks = _callbacks(log_id)
        self._kept.append(callbacks)
        fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)

    def before_run(self) -> None:
        """Point fmpy's (single, process-wide) logger proxy back at our logger: other fmpy
        users in the process (e.g. simulate_fmu) may have redirected it."""
        if _LOGGER is not None:
            cb = fmi2CallbackFunctions()
            cb.logger = _LOGGER
            addLoggerProxy(byref(cb))

    def enter_initialization(self, fmu: Any, t0: float) -> None:
        fmu.setupExperiment(startTime=t0)
        fmu.enterInitializationMode()

    def type_suffix(self, t: str) -> str:
        if t in FLOAT_TYPES:
            return "Real"
        return "Integer" if t == "Enumeration" else t

    def array_call(self, fn, comp, vr, n: int, values) -> int:
        return fn(comp, vr, n, values)

    def fast_array_call(
        self, addr: int, comp, vr, values, size, keep: object = None
    ) -> Callable[[], int]:
        fn = _ARRAY(addr)

        def call(keep=keep) -> int:
            return fn(comp, vr, size, values)

        return call

    def do_step(self, fn, comp, t: float, h: float) -> int:
        return fn(comp, t, h, 0)

    def stepper(self, addr: int, comp) -> Callable[[float, float], int]:
        fn = _DO_STEP(addr)

        def step(t: float, h: float) -> int:
            return fn(comp, t, h, 0)

        return step

    def update_discrete_states(self, fmu: Any) -> tuple:
        return fmu.newDiscreteStates()

    def needs_completed_step(self, me: Any) -> bool:
        return bool(me.needsCompletedIntegratorStep)
