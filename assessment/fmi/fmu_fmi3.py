"""FMI 3.0 under the interface of :class:`assessment.fmi.fmu_fmi.FmiVersion`.

FMI 3 passes the logger to instantiate as a plain function (not variadic), so each instance
gets its own, routed to its log. doStep reports a request to terminate in an output flag.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from ctypes import byref, c_bool, c_double, c_int, c_size_t, c_void_p
from typing import Any

from fmpy.fmi3 import FMU3Model, FMU3Slave

from assessment.config.requirements import FLOAT_TYPES
from assessment.fmi.fmu_fmi import TERMINATED, FmiVersion
from assessment.fmi.fmu_log import record

_ARRAY = ctypes.CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p, c_size_t)
_DO_STEP = ctypes.CFUNCTYPE(
    c_int, c_void_p, c_double, c_double, c_bool, c_void_p, c_void_p, c_void_p, c_void_p
)


class Fmi3(FmiVersion):
    major, prefix, flag = 3, "fmi3", c_bool
    derivatives = "fmi3GetContinuousStateDerivatives"

    def fmpy_class(self, kind: str) -> type:
        return FMU3Slave if kind == "cs" else FMU3Model

    def instantiate(self, fmu: Any, log_id: int, logging_on: bool) -> None:
        def log(env, status, category, message):
            record(log_id, status, category, message)

        fmu.instantiate(logMessage=log, loggingOn=logging_on)

    def enter_initialization(self, fmu: Any, t0: float) -> None:
        fmu.enterInitializationMode(startTime=t0)

    def type_suffix(self, t: str) -> str:
        if t in FLOAT_TYPES:
            return "Float64"
        return "Int64" if t == "Enumeration" else t

    def array_call(self, fn, comp, vr, n: int, values) -> int:
        return fn(comp, vr, n, values, n)

    def fast_array_call(
        self, addr: int, comp, vr, values, size, keep: object = None
    ) -> Callable[[], int]:
        fn = _ARRAY(addr)

        def call(keep=keep) -> int:
            return fn(comp, vr, size, values, size)

        return call

    def do_step(self, fn, comp, t: float, h: float) -> int:
        event, term, early, last = c_bool(), c_bool(), c_bool(), c_double()
        status = fn(comp, t, h, False, byref(event), byref(term), byref(early), byref(last))
        return TERMINATED if status <= 1 and term.value else status

    def stepper(self, addr: int, comp) -> Callable[[float, float], int]:
        fn = _DO_STEP(addr)
        flags = [c_bool(), c_bool(), c_bool(), c_double()]
        event, term, early, last = (c_void_p(ctypes.addressof(x)) for x in flags)

        def step(t: float, h: float, flags=flags) -> int:
            status = fn(comp, t, h, False, event, term, early, last)
            return TERMINATED if status <= 1 and flags[1].value else status

        return step

    def update_discrete_states(self, fmu: Any) -> tuple:
        return fmu.updateDiscreteStates()

    def needs_completed_step(self, me: Any) -> bool:
        return not me.completedIntegratorStepNotNeeded
