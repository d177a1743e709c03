"""The raw FMI calls of the tight loops, with prebuilt arguments (fmpy's checked wrappers cost
several times a model's own work per call): the ports that read and write the loop's
variables, and the calls model exchange's CVode makes. Part of the FMU layer
(:mod:`assessment.fmi.fmu`, :mod:`assessment.fmi.fmu_me`), which alone uses them; what differs between
FMI versions comes from the instance's adapter (``inst.fmi``).
"""

from __future__ import annotations

import ctypes
import functools
import math
from collections.abc import Callable
from ctypes import POINTER, c_double, c_int, c_size_t, c_uint, c_void_p
from typing import TYPE_CHECKING

from assessment.fmi.fmu_fmi import address as _address
from assessment.fmi.fmu_log import STATUS

if TYPE_CHECKING:
    from assessment.fmi.fmu_description import VariableInfo
    from assessment.fmi.fmu_instance import FmuInstance


class RealPort:
    """Reads or writes a fixed list of float variables in one FMI call (preallocated arrays).

    ``values`` (a ctypes double array of length n) is the buffer: ``write()`` sends it,
    ``read()`` fills it; both return the FMI status (0 OK, 1 warning, > 1 failed).
    """

    def __init__(self, inst: FmuInstance, vrs: list[int]):
        self._inst = inst
        self.n = len(vrs)
        self.vr = (c_uint * self.n)(*vrs)
        self.values = (c_double * self.n)()
        self._vr_p = ctypes.cast(self.vr, POINTER(c_uint))
        self._val_p = ctypes.cast(self.values, POINTER(c_double))

    def write(self) -> int:
        inst = self._inst
        return inst.fmi.array_call(
            inst.set_real_fn, inst.fmu.component, self._vr_p, self.n, self._val_p
        )

    def read(self) -> int:
        inst = self._inst
        return inst.fmi.array_call(
            inst.get_real_fn, inst.fmu.component, self._vr_p, self.n, self._val_p
        )

    def fast(self) -> tuple[Callable[[], int], Callable[[], int]]:
        """(write, read) as closures over the raw FMI calls with prebuilt arguments, for tight
        loops (about half the cost of a call through fmpy's prototypes). Take them anew for
        each run: they hold the instance pointer of the moment."""
        inst, size = self._inst, c_size_t(self.n)
        comp = c_void_p(inst.component_address())
        vr, val = c_void_p(ctypes.addressof(self.vr)), c_void_p(ctypes.addressof(self.values))
        keep = (self.vr, self.values)  # the closures keep the buffers alive
        fmi = inst.fmi
        write = fmi.fast_array_call(_address(inst.set_real_fn), comp, vr, val, size, keep)
        read = fmi.fast_array_call(_address(inst.get_real_fn), comp, vr, val, size, keep)
        return write, read


class MixedPort:
    """A port over variables of other types than Float64 (FMI 3 Float32 and Int*, FMI 2
    Integer, Booleans), with RealPort's interface: ``values`` holds them as doubles, each
    ``write()``/``read()`` makes one FMI call per type (integers rounded, Booleans 0/1)."""

    def __init__(self, inst: FmuInstance, variables: list[VariableInfo]):
        self._inst = inst
        self.n = len(variables)
        self.values = (c_double * self.n)()
        prefix = inst.fmi.prefix
        by_type: dict[str, list[int]] = {}
        for i, v in enumerate(variables):
            by_type.setdefault(inst.fmi.type_suffix(v.type), []).append(i)
        self._groups = []
        for name, idx in by_type.items():
            get_fn = inst.fmu._functions[f"{prefix}Get{name}"]
            set_fn = inst.fmu._functions[f"{prefix}Set{name}"]
            ctype = get_fn.argtypes[3]._type_
            vr = (c_uint * len(idx))(*(variables[i].value_reference for i in idx))
            buf = (ctype * len(idx))()
            kind = "bool" if name == "Boolean" else "float" if name.startswith("Float") else "int"
            self._groups.append((idx, vr, buf, get_fn, set_fn, kind))

    def _call(self, fn, vr, buf) -> int:
        return self._inst.fmi.array_call(fn, self._inst.fmu.component, vr, len(vr), buf)

    def write(self) -> int:
        status = 0
        for idx, vr, buf, _, set_fn, kind in self._groups:
            for j, i in enumerate(idx):
                x = self.values[i]
                buf[j] = bool(x) if kind == "bool" else x if kind == "float" else round(x)
            status = max(status, self._call(set_fn, vr, buf))
        return status

    def read(self) -> int:
        status = 0
        for idx, vr, buf, get_fn, _, _ in self._groups:
            status = max(status, self._call(get_fn, vr, buf))
            for j, i in enumerate(idx):
                self.values[i] = float(buf[j])
        return status

    def fast(self) -> tuple[Callable[[], int], Callable[[], int]]:
        """(write, read), as RealPort gives them."""
        return self.write, self.read


@functools.lru_cache(maxsize=1)
def cvode_step_calls():
    """CVodeGetLastStep, CVodeSetInitStep and CVodeSetStopTime of the SUNDIALS library fmpy
    ships."""
    # Here, not at the top: fmpy.sundials loads the SUNDIALS libraries and costs 20-40 ms on
    # top of fmpy's own import (measured on the development machine); only model exchange
    # needs it.
    from fmpy.sundials.libraries import sundials_cvode

    get_last, set_init = sundials_cvode.CVodeGetLastStep, sundials_cvode.CVodeSetInitStep
    set_stop = sundials_cvode.CVodeSetStopTime
    get_last.argtypes, set_init.argtypes = [c_void_p, POINTER(c_double)], [c_void_p, c_double]
    set_stop.argtypes = [c_void_p, c_double]
    get_last.restype = set_init.restype = set_stop.restype = c_int
    return get_last, set_init, set_stop


class SolverFailed(Exception):
    """CVode could not make a step: args (its message, the time it reached)."""


class StateCalls:
    """The calls CVode's right-hand side and root functions make, straight to the FMU's C
    functions (fmpy's checked wrappers cost several times the model's own work per call).
    A failing status cannot raise inside the solver's callback: it is kept in ``failed``
    (a phrase) for the step to raise; a failed derivative evaluation in ``dx_failed`` (the
    right-hand side reports it to CVode as recoverable). Each call returns whether it
    succeeded."""

    def __init__(self, inst: FmuInstance):
        f, fmi = inst.fmu._functions, inst.fmi
        prefix = fmi.prefix
        comp = c_void_p(inst.component_address())
        vec = ctypes.CFUNCTYPE(c_int, c_void_p, POINTER(c_double), c_size_t)

        def raw(name: str, proto):
            return proto(_address(f[name]))

        set_time = raw(f"{prefix}SetTime", ctypes.CFUNCTYPE(c_int, c_void_p, c_double))
        set_x = raw(f"{prefix}SetContinuousStates", vec)
        get_x = raw(f"{prefix}GetContinuousStates", vec)
        get_dx = raw(fmi.derivatives, vec)
        get_z = raw(f"{prefix}GetEventIndicators", vec)
        get_nominals = raw(f"{prefix}GetNominalsOfContinuousStates", vec)
        flag = fmi.flag
        completed = raw(
            f"{prefix}CompletedIntegratorStep",
            ctypes.CFUNCTYPE(c_int, c_void_p, flag, POINTER(flag), POINTER(flag)),
        )
        enter_event, terminate = flag(), flag()
        self.failed: str | None = None

        def check(status: int, what: str) -> bool:
            if status > 1:
                if self.failed is None:
                    self.failed = f"{what} returned {STATUS[min(status, 5)]}"
                return False
            return True

        self.time = math.nan  # the last time set (s)

        def set_time_checked(t: float) -> bool:
            self.time = t
            return check(set_time(comp, t), "setting the time")

        self.set_time = set_time_checked
        self.set_x = lambda x, n: check(set_x(comp, x, n), "setting the states")
        self.get_x = lambda x, n: check(get_x(comp, x, n), "reading the states")
        self.get_z = lambda z, n: check(get_z(comp, z, n), "reading the event indicators")
        self.get_nominals = lambda x, n: check(get_nominals(comp, x, n), "reading the nominals")
        #: Failed derivative evaluations since the last look: the solver retries those with a
        #: shorter step (a trial step the model cannot evaluate), so they are no failure yet.
        self.dx_failures = 0

        def get_dx_checked(dx, n) -> bool:
            status = get_dx(comp, dx, n)
            if status > 1:
                self.dx_failures += 1
                self.dx_failed = f"reading the derivatives returned {STATUS[min(status, 5)]}"
                return False
            return True

        self.dx_failed: str | None = None
        self.get_dx = get_dx_checked

        def completed_step() -> tuple[bool, bool]:
            check(completed(comp, 0, enter_event, terminate), "completedIntegratorStep")
            return bool(enter_event.value), bool(terminate.value)

        self.completed_step = completed_step


class NoInput:
    """fmpy's CVode wrapper applies an input table in its root function; ours are set per step."""

    def apply(self, *args, **kwargs) -> None:
        pass
