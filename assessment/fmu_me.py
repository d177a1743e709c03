"""Model exchange, integrated with fmpy's CVode: BDF, variable step, state and time events,
relative tolerance min(the default experiment's, 1e-8).

The reason to run an FMU as model exchange is usually that it is stiff and its own
co-simulation solver diverges; an explicit fixed-step method (RK4) would fail on exactly those
models and would miss events, while CVode's error control and BDF handle both. CVode never
steps past a communication point and goes on across the jumps of the inputs there, its error
control shortening the step, so that its Jacobian is kept; it is restarted where a run starts
and at events.
"""

from __future__ import annotations

import math
from ctypes import byref, c_double
from typing import TYPE_CHECKING

from assessment import sandbox
from assessment.errors import SimulationError
from assessment.rawcalls import NoInput, SolverFailed, StateCalls, cvode_step_calls

if TYPE_CHECKING:  # annotations only: assessment.fmu imports this module
    from assessment.fmu import FmuSystem


class ModelExchange:
    """The CVode integration of one :class:`~assessment.fmu.FmuSystem` opened as model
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
        self._event_iteration()
        self._inst.fmu.enterContinuousTimeMode()
        self._ensure_solver(t0)
        self.fresh = True

    def _ensure_solver(self, t0: float) -> None:
        md = self._inst.md
        comp = self._inst.component_address()
        if self._solver is None or self._component != comp:
            # Here, not at the top: fmpy.sundials loads the SUNDIALS libraries and costs
            # 20-40 ms on top of fmpy's own import (measured on the development machine);
            # only model exchange needs it.
            from fmpy.sundials import CVodeSolver

            calls = StateCalls(self._inst)
            self._solver = CVodeSolver(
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
        if self.fresh:  # a new run, or a restored state: the solver starts there
            self._restart(t)
            self.fresh = False
        # CVode never steps past the communication point (it would integrate with the
        # inputs of this step beyond it). At the next one the inputs may jump: the multistep
        # method goes on, its error control shortening the step there, which keeps its
        # Jacobian (a restart would compute it anew by finite differences, one evaluation
        # per state, at every communication point). Should it fail on a jump, the step is
        # made again from a restart at t.
        calls, nx = self._calls, self._solver.nx
        saved = (c_double * nx)()
        calls.get_x(saved, nx)
        cvode_step_calls()[2](self._solver.cvode_mem, t + h)
        try:
            self._integrate(t, t + h)
        except SolverFailed:
            calls.set_time(t)
            calls.set_x(saved, nx)
            self._restart(t)
            try:
                self._integrate(t, t + h)
            except SolverFailed as exc:
                raise self.system.failure(exc.args[0], exc.args[1]) from exc

    def _integrate(self, t: float, t_end: float) -> None:
        """CVode from t to t_end with the FMU's events; SolverFailed when CVode gives up."""
        time = t
        while time < t_end and not math.isclose(time, t_end, rel_tol=1e-12, abs_tol=1e-12):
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
        try:
            returned, roots, time = self._solver.step(time, target)
        except RuntimeError as exc:  # CVode's error: the step could not be made
            calls.failed = None
            raise SolverFailed(str(exc), time) from exc
        state_event = returned and bool(roots.any())  # not the stop time's return
        calls.set_time(time)
        step_event = False
        if self._needs_completed_step:
            step_event, terminate = calls.completed_step()
            if terminate:
                raise self.system.failure("the FMU requested termination", time)
        if calls.failed:
            what, calls.failed = calls.failed, None
            raise self.system.failure(what, time)
        return time, state_event or step_event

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

    def _restart(self, time: float) -> None:
        """Restart CVode at ``time`` (inputs changed, or an event) with the step it last took
        as its first: its own estimate of a first step costs several evaluations each time."""
        solver, last = self._solver, c_double()
        get_last, set_init, _ = cvode_step_calls()
        get_last(solver.cvode_mem, byref(last))
        solver.reset(time)
        if last.value > 0:
            set_init(solver.cvode_mem, last.value)
