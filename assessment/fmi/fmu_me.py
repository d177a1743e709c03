"""Model exchange, integrated with fmpy's CVode: BDF, variable step, state and time events,
relative tolerance min(the default experiment's, 1e-8).

The reason to run an FMU as model exchange is usually that it is stiff and its own
co-simulation solver diverges; an explicit fixed-step method (RK4) would fail on exactly those
models and would miss events, while CVode's error control and BDF handle both. CVode never
steps past a communication point and goes on across the jumps of the inputs there, its error
control shortening the step, so that its Jacobian is kept; it is restarted where a run starts
and at events.

The FMI state machine is followed as the standard draws it: after initialisation the event
mode (an event iteration), then continuous-time mode, where only SetTime, SetContinuousStates,
the getters and CompletedIntegratorStep are called; at a state or time event back to event
mode and out again. A model without continuous states is integrated with one dummy state that
never reaches the FMU. A derivative evaluation that the FMU refuses (a trial state it cannot
evaluate, e.g. a medium outside its tables) is reported to CVode as recoverable, so that it
retries with a shorter step; should CVode give up, the step is made once more from a restart
at its start with a first step of ``RETRY_FIRST_STEP`` of the communication step, and only
then is it a failure. CVode's own messages are counted (:class:`~assessment.fmi.fmu_log.SolverLog`)
and summarised in failures and warnings, never printed.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from ctypes import byref, c_double, c_int, c_void_p
from typing import TYPE_CHECKING

import numpy as np

from assessment.errors import SimulationError
from assessment.fmi.fmu_log import SolverLog
from assessment.fmi.rawcalls import NoInput, SolverFailed, StateCalls, cvode_step_calls
from assessment.loop import sandbox

if TYPE_CHECKING:  # annotations only: assessment.fmi.fmu imports this module
    from assessment.fmi.fmu import FmuSystem

#: CVode's tasks: to the target in as many internal steps as it takes, or one internal step
#: per call (CV_NORMAL, CV_ONE_STEP of SUNDIALS).
CV_NORMAL, CV_ONE_STEP = 1, 2

#: CVode's steps within one communication step before it counts as stuck.
MAX_STEPS = 5000

#: The first step of the retry after CVode gave up, as a share of the communication step.
RETRY_FIRST_STEP = 1e-4


@functools.lru_cache(maxsize=1)
def _sundials() -> dict:
    """What of fmpy's SUNDIALS bindings the solver uses (loaded on first use: fmpy.sundials
    loads the SUNDIALS libraries, which only model exchange needs)."""
    # Here, not at the top: fmpy.sundials loads the SUNDIALS libraries and costs 20-40 ms on
    # top of fmpy's own import (measured on the development machine); only model exchange
    # needs them.
    from fmpy.sundials import CVodeSolver  # (see above)
    from fmpy.sundials.cvode import CV_ROOT_RETURN, CVode, CVodeGetRootInfo  # (see above)
    from fmpy.sundials.libraries import sundials_core  # (see above)
    from fmpy.sundials.nvector_serial import NV_DATA_S  # (see above)
    from fmpy.sundials.sundials_context import SUNContext_PushErrHandler  # (see above)

    clear = sundials_core.SUNContext_ClearErrHandlers
    clear.argtypes, clear.restype = [c_void_p], c_int
    return {
        "base": CVodeSolver, "root_return": CV_ROOT_RETURN, "cvode": CVode,
        "root_info": CVodeGetRootInfo, "data": NV_DATA_S, "clear": clear,
        "push": SUNContext_PushErrHandler,
    }  # fmt: skip


def _rhs(solver, t, y, ydot) -> int:
    """CVode's right-hand side: 0, 1 (recoverable: the FMU refused these states, CVode tries
    a shorter step) or -1 (another call failed: CVode stops)."""
    calls, data = solver.calls, _sundials()["data"]
    solver.t_last = t
    calls.set_time(t)
    if solver.discrete:
        data(ydot)[0] = 0.0
        return 0 if calls.failed is None else -1
    calls.set_x(data(y), solver.nx)
    if calls.failed is not None:
        return -1
    return 0 if calls.get_dx(data(ydot), solver.nx) else 1


def _one_step(solver, t_next: float) -> tuple[bool, np.ndarray, float]:
    """CVode towards t_next (never past the stop time set): (a state event?, the roots, the
    time reached). One internal step when ``solver.one_step``, so that the FMU hears of every
    completed integrator step, else up to t_next. RuntimeError when CVode fails."""
    sd = _sundials()
    if not solver.discrete:
        solver.get_x(solver.px, solver.nx)
    tret = c_double(0.0)
    task = CV_ONE_STEP if solver.one_step else CV_NORMAL
    flag = sd["cvode"](solver.cvode_mem, t_next, solver.x, byref(tret), task)
    if not solver.discrete:
        solver.set_x(solver.px, solver.nx)
    roots = np.zeros(solver.nz, dtype=np.int32)
    if flag == sd["root_return"]:
        sd["root_info"](solver.cvode_mem, np.ctypeslib.as_ctypes(roots))
    elif flag < 0:
        said = solver.error_info[3] if solver.error_info else f"flag {flag}"
        raise RuntimeError(f"CVode: {' '.join(said.split())}")
    return flag == sd["root_return"], roots, tret.value


@functools.lru_cache(maxsize=1)
def _solver_class() -> type:
    """fmpy's CVodeSolver with our right-hand side, one internal step per call and an error
    handler that counts instead of printing."""
    sd = _sundials()

    class Solver(sd["base"]):
        """CVode over the FMU: a refused derivative evaluation is a recoverable failure of the
        right-hand side (CVode retries shorter), any other refused call stops it; its error
        messages go to ``log`` (SUNDIALS's default handler, which prints, is removed)."""

        def __init__(self, *args, calls: StateCalls, log: SolverLog, **kwargs):
            self.calls, self.log, self.t_last = calls, log, math.nan
            self.one_step = True  # each internal step returns (completedIntegratorStep)
            super().__init__(*args, **kwargs)
            sd["clear"](self.sunctx)
            sd["push"](self.sunctx, self.ehfun_, None)

        def f(self, t, y, ydot, user_data):
            return _rhs(self, t, y, ydot)

        def step(self, t, tNext):  # noqa: N803 - fmpy's name
            return _one_step(self, tNext)

        def ehfun(self, line, func, file, msg, err_code, err_user_data, sunctx) -> None:
            super().ehfun(line, func, file, msg, err_code, err_user_data, sunctx)
            t = self.t_last if math.isfinite(self.t_last) else self.calls.time
            self.log.add(t, msg.decode("utf-8", "replace") if msg else "")

    return Solver


class EventPort:
    """A port over inputs of which some are discrete (Booleans, integers, discrete reals) for
    model exchange, with the interface of :class:`~assessment.fmi.rawcalls.RealPort`: the
    continuous ones are set in continuous-time mode, the discrete ones only when they change,
    in event mode (:meth:`ModelExchange.in_event_mode`)."""

    def __init__(self, me: ModelExchange, continuous, discrete, split: list[bool]):
        self._me, self._cont, self._disc, self._split = me, continuous, discrete, split
        self.n = len(split)
        self.values = (c_double * self.n)()
        self._set: tuple[float, ...] | None = None  # the discrete values the FMU has

    def _parts(self) -> tuple[list[float], list[float]]:
        cont = [self.values[i] for i, d in enumerate(self._split) if not d]
        disc = [self.values[i] for i, d in enumerate(self._split) if d]
        return cont, disc

    def write(self) -> int:
        cont, disc = self._parts()
        status = 0
        if self._cont is not None:
            self._cont.values[:] = cont
            status = self._cont.write()
        if tuple(disc) != self._set:
            self._disc.values[:] = disc
            self._me.in_event_mode(self._disc.write, "setting the discrete inputs")
            self._set = tuple(disc)
        return status

    def read(self) -> int:
        status = 0
        parts = [p for p in (self._cont, self._disc) if p is not None]
        for p in parts:
            status = max(status, p.read())
        it = {False: iter(self._cont.values if self._cont else ()), True: iter(self._disc.values)}
        for i, d in enumerate(self._split):
            self.values[i] = next(it[d])
        return status

    def forget(self) -> None:
        """The FMU's values are unknown (a new run, a restored state): the next write sets the
        discrete inputs again."""
        self._set = None

    def fast(self) -> tuple[Callable[[], int], Callable[[], int]]:
        self.forget()  # taken at the start of each run
        return self.write, self.read


class ModelExchange:
    """The CVode integration of one :class:`~assessment.fmi.fmu.FmuSystem` opened as model
    exchange: its solver (made on first use, again when the instance or the tolerance
    changes), the next time event, and whether the next step starts afresh."""

    def __init__(self, system: FmuSystem):
        self.system = system
        self._inst = system._inst
        self._solver = None
        self._calls: StateCalls | None = None
        self._tolerance: float | None = None
        self._component: int | None = None
        self._needs_completed_step = False
        self.fresh = True  # the next step restarts the solver
        self.next_event_time: float | None = None
        #: CVode's messages since the last run started (see :meth:`start`), and in all runs.
        self.total = SolverLog()
        self.log = SolverLog(self.total)
        #: Steps in which CVode recovered from derivative evaluations the FMU refused: this
        #: run, and in all runs.
        self.recovered = self.recovered_total = 0

    @property
    def tolerance(self) -> float:
        """CVode's relative tolerance: min(the default experiment's (or 1e-6), 1e-8) unless
        set (before the first step)."""
        if self._tolerance is not None:
            return self._tolerance
        return min(self.system.info.default_experiment.tolerance or 1e-6, 1e-8)

    @tolerance.setter
    def tolerance(self, value: float) -> None:
        self._tolerance = float(value)
        self._solver = None

    def start(self, t0: float) -> None:
        """After initialisation: the first event iteration, continuous-time mode, the solver."""
        self.log.clear()
        self.recovered = 0
        self._event_iteration()
        self._inst.fmu.enterContinuousTimeMode()
        self._ensure_solver(t0)
        self.fresh = True

    @property
    def nx(self) -> int:
        """The FMU's number of continuous states (CVode integrates a dummy one when 0)."""
        return int(self._inst.md.numberOfContinuousStates)

    def _ensure_solver(self, t0: float) -> None:
        md = self._inst.md
        comp = self._inst.component_address()
        if self._solver is None or self._component != comp:
            calls = StateCalls(self._inst)
            self._solver = _solver_class()(
                nx=md.numberOfContinuousStates,
                nz=md.numberOfEventIndicators,
                get_x=calls.get_x,
                set_x=calls.set_x,
                get_dx=calls.get_dx,
                get_z=calls.get_z,
                get_nominals=calls.get_nominals,
                set_time=calls.set_time,
                input=NoInput(),
                startTime=t0,
                relativeTolerance=self.tolerance,
                maxNumSteps=5000,
                calls=calls,
                log=self.log,
            )
            self._calls, self._component = calls, comp

    def _event_iteration(self) -> None:
        fmu, fmi = self._inst.fmu, self._inst.fmi
        needed, terminate = True, False
        while needed and not terminate:
            needed, terminate, _, _, defined, next_time = fmi.update_discrete_states(fmu)
        if terminate:
            raise self.system.failure("the FMU requested termination at an event", self.system.time)
        self.next_event_time = next_time if defined else None

    def step(self, t: float, h: float) -> None:
        """Integrate from t to t + h (s) with the inputs set; SimulationError on failure."""
        sandbox.beat(t)
        self._ensure_solver(t)
        self._needs_completed_step = self._inst.fmi.needs_completed_step(
            self._inst.md.modelExchange
        )
        # An FMU that wants to hear of every completed integrator step gets it; one that
        # does not is integrated to the target in one call (less overhead per step).
        self._solver.one_step = self._needs_completed_step
        if self.fresh:  # a new run, or a restored state: the solver starts there
            self._restart(t)
            self.fresh = False
        # CVode never steps past the communication point (it would integrate with the
        # inputs of this step beyond it). At the next one the inputs may jump: the multistep
        # method goes on, its error control shortening the step there, which keeps its
        # Jacobian (a restart would compute it anew by finite differences, one evaluation
        # per state, at every communication point). Should it fail on a jump, the step is
        # made again from a restart at t.
        calls, nx = self._calls, self.nx
        saved = (c_double * max(nx, 1))()
        if nx:
            calls.get_x(saved, nx)
        try:
            self._integrate(t, t + h)
        except SolverFailed:
            # Once more from the start of the step, with a short first step: CVode's own
            # retries keep its step history, which may be what cannot be evaluated.
            calls.failed = calls.dx_failed = None
            calls.set_time(t)
            if nx:
                calls.set_x(saved, nx)
            self._restart(t, first_step=RETRY_FIRST_STEP * h)
            try:
                self._integrate(t, t + h)
            except SolverFailed as exc:
                raise self.system.failure(self._reason(exc.args[0]), exc.args[1]) from exc

    def note(self) -> str | None:
        """What the solver met over every run so far, as a sentence for the user (messages,
        derivative evaluations the FMU refused and CVode recovered from), or None."""
        parts = []
        if self.recovered_total:
            parts.append(
                f"the FMU refused the derivatives at trial points of {self.recovered_total} "
                f"solver step{'s' if self.recovered_total > 1 else ''}, each made again "
                "shorter"
            )
        said = self.total.summary()
        if said:
            parts.append(said)
        return ("model exchange: " + "; ".join(parts)) if parts else None

    def _reason(self, what: str) -> str:
        """What failed, with the derivative evaluations refused and CVode's messages."""
        said = self.log.summary()
        return what + (f" ({said})" if said else "")

    def _integrate(self, t: float, t_end: float) -> None:
        """CVode from t to t_end with the FMU's events; SolverFailed when CVode gives up."""
        time, steps = t, 0
        while time < t_end and not math.isclose(time, t_end, rel_tol=1e-12, abs_tol=1e-12):
            steps += 1
            if steps > MAX_STEPS:
                raise SolverFailed(
                    f"the solver took {MAX_STEPS} steps within one communication step "
                    f"({t:g}..{t_end:g} s) and reached t = {time:.9g} s only",
                    time,
                )
            target, time_event = t_end, False
            ne = self.next_event_time
            if ne is not None and ne <= t_end + 1e-12 * max(1.0, abs(t_end)):
                target, time_event = min(ne, t_end), True
            time, event = self._advance(time, target)
            time_event = time_event and math.isclose(time, target, rel_tol=1e-12, abs_tol=1e-12)
            if event or time_event:
                self._handle_event(time)

    def _advance(self, time: float, target: float) -> tuple[float, bool]:
        """One CVode step towards ``target``: (the time reached, whether a state event or the
        FMU's completed step asks for event mode)."""
        calls = self._calls
        cvode_step_calls()[2](self._solver.cvode_mem, target)  # re-armed: cleared once reached
        try:
            returned, roots, time = self._solver.step(time, target)
        except RuntimeError as exc:  # CVode's error: the step could not be made
            what = calls.failed or calls.dx_failed
            calls.failed = calls.dx_failed = None
            why = f"{what}, and the solver gave up" if what else "the solver gave up"
            raise SolverFailed(f"{why}: {exc}", time) from exc
        if calls.dx_failed is not None:  # refused at a trial point only: CVode went shorter
            self.recovered += 1
            self.recovered_total += 1
            calls.dx_failed = None
        state_event = returned and bool(roots.any())
        calls.set_time(time)
        step_event = False
        if self._needs_completed_step:
            step_event, terminate = calls.completed_step()
            if terminate:
                raise self.system.failure("the FMU requested termination", time)
        if calls.failed:
            what, calls.failed = calls.failed, None
            raise self.system.failure(self._reason(what), time)
        return time, state_event or step_event

    def in_event_mode(self, change: Callable[[], int], what: str) -> None:
        """Make ``change`` (a call that sets discrete inputs or parameters; its FMI status) in
        event mode, as the standard wants them changed: enter it, change, the event
        iteration, back to continuous-time mode; the solver restarts there."""
        fmu, t = self._inst.fmu, self.system.time
        try:
            fmu.enterEventMode()
            status = change()
            if status > 1:
                raise self.system.failure(f"{what} failed", t)
            self._event_iteration()
            fmu.enterContinuousTimeMode()
        except SimulationError:
            raise
        except Exception as exc:  # noqa: BLE001 - fmpy's FMICallException
            raise self.system.failure(f"{what} failed ({exc})", t) from exc
        self.fresh = True

    def _handle_event(self, time: float) -> None:
        fmu = self._inst.fmu
        try:
            fmu.enterEventMode()
            self._event_iteration()
            fmu.enterContinuousTimeMode()
        except SimulationError:
            raise
        except Exception as exc:  # noqa: BLE001 - fmpy's FMICallException
            raise self.system.failure(str(exc), time) from exc
        self._restart(time)

    def _restart(self, time: float, *, first_step: float | None = None) -> None:
        """Restart CVode at ``time`` (inputs changed, or an event) with the step it last took
        as its first (its own estimate of a first step costs several evaluations each time),
        or with ``first_step`` (s)."""
        solver, last = self._solver, c_double()
        get_last, set_init, _ = cvode_step_calls()
        get_last(solver.cvode_mem, byref(last))
        solver.reset(time)
        step = first_step if first_step is not None else last.value
        if step > 0:
            set_init(solver.cvode_mem, step)
