"""A scenario made ready to simulate: the design space, its input series, and its start state.

The DOE varies the ranged parameters of the setpoint and disturbance functions; one point of
that space is a scenario. ``PreparedScenario`` turns a point into the time series r(t), z(t) on
the communication grid, brings the system to the quasi-steady state at the setpoint just before
the assessment window (once per scenario: open loop at the steady-state output u*), and then
simulates any PID over the window from that state. Tested run, every reference evaluation and the
verification of a suggestion all start from the same state, so their KPIs compare step responses
and nothing else.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np

from assessment.advice import kpi
from assessment.config.loading import Config, PidConfig
from assessment.doe import signals
from assessment.errors import SimulationError
from assessment.fmi import fmu
from assessment.fmi.fmu_description import FmuWarning
from assessment.loop import cosim
from assessment.loop.controllers import ConstantOutput, Controller, PidController
from assessment.reference import plant


@dataclass(frozen=True)
class DesignParameter:
    """One dimension of the design space: ``name`` as reported ("setpoint.final",
    "T_air_in.value"), the signal it belongs to (None for the setpoint, else the FMU input) and
    the function parameter it sets."""

    name: str
    variable: str | None
    key: str
    lo: float
    hi: float


def design_parameters(cfg: Config) -> list[DesignParameter]:
    """The dimensions of the design space, setpoint first, then disturbances in config order."""
    out = []
    for key, (lo, hi) in signals.varied_parameters(cfg.doe.setpoint.spec).items():
        out.append(DesignParameter(f"setpoint.{key}", None, key, lo, hi))
    for d in cfg.doe.disturbances:
        for key, (lo, hi) in signals.varied_parameters(d.spec).items():
            out.append(DesignParameter(f"{d.variable}.{key}", d.variable, key, lo, hi))
    return out


def resolved_signals(cfg: Config, parameters: dict[str, float]) -> tuple[dict, dict[str, dict]]:
    """The setpoint spec and the disturbance specs (FMU input -> spec) with the scenario's values."""
    dims = design_parameters(cfg)

    def values_of(variable: str | None) -> dict[str, float]:
        return {p.key: float(parameters[p.name]) for p in dims if p.variable == variable}

    setpoint = signals.resolve(cfg.doe.setpoint.spec, values_of(None))
    disturbances = {
        d.variable: signals.resolve(d.spec, values_of(d.variable)) for d in cfg.doe.disturbances
    }
    return setpoint, disturbances


def make_controller(pid: PidConfig, h: float) -> PidController:
    """A built-in PID from its config, for communication step ``h`` (s)."""
    return PidController(
        pid.kp,
        pid.ti,
        pid.td,
        h=h,
        u_min=pid.u_min,
        u_max=pid.u_max,
        action=pid.action,
        anti_windup=pid.anti_windup,
        tracking_time=pid.tracking_time,
        derivative_filter=pid.derivative_filter,
        sample_time=pid.sample_time,
    )


class PreparedScenario:
    """The inputs and start state of one scenario, ready to simulate PIDs over its window.

    Opens the system FMU (once per process; ``fmu.open_system`` caches it) and runs the
    initialization phase when constructed.
    """

    def __init__(self, cfg: Config, parameters: dict[str, float], *, u_start: float | None = None):
        # The FMU's quirks are collected in ``warnings`` (reported with the scenario) instead
        # of being printed once per simulation.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FmuWarning)
            self._prepare(cfg, parameters, u_start)

    def _prepare(self, cfg: Config, parameters: dict[str, float], u_start: float | None) -> None:
        self.cfg = cfg
        sim = cfg.simulation
        self.h = sim.step
        self.n_init, self.n_total = sim.n_init, sim.n_steps
        self.t_step = self.n_init * self.h
        t = np.arange(self.n_total + 1, dtype=float) * self.h
        setpoint, disturbances = resolved_signals(cfg, parameters)
        default_time = sim.initialization_time
        r_full = signals.evaluate(setpoint, t, default_time=default_time)
        z_full = {
            var: signals.evaluate(spec, t, default_time=default_time)
            for var, spec in disturbances.items()
        }
        self.system = fmu.open_system(
            cfg.system.resolve_fmu(),
            fmi_type=cfg.system.fmi_type,
            parameters=dict(cfg.system.parameters),
        )
        self.system.warn_horizon(float(sim.time))  # the whole run, not the first of its parts
        self.system.check_variables(self._variable_pointers())
        #: The loop's port onto the system: every run of the scenario goes through it.
        self.port = self.system.bind(
            y=cfg.system.y, u=cfg.system.u, r=cfg.system.r, u_scale=cfg.system.u_scale
        )
        # Values just before the window hold during the initialization: the quasi-steady state
        # the step starts from.
        k0 = max(self.n_init - 1, 0)
        inputs = dict(cfg.system.inputs)
        inputs.update({var: float(z[k0]) for var, z in z_full.items()})
        limits = self._limits()
        # With action "auto" the search also gives the plant's sense: it cannot be skipped.
        if u_start is None or cfg.controller.get("action") == "auto":
            self.start = cosim.find_steady_state(
                self.port,
                y_target=float(r_full[k0]),
                u_min=limits[0],
                u_max=limits[1],
                action=limits[2],
                inputs=inputs,
                t_end=self.t_step,
                h=self.h,
            )
        else:  # prepared before: its steady output is known, one run restores the state
            self.start = cosim.hold_output(
                self.port,
                u=u_start,
                y_target=float(r_full[k0]),
                inputs=inputs,
                t_end=self.t_step,
                h=self.h,
            )
        self.inputs = dict(cfg.system.inputs)
        self.r_before = float(r_full[k0])
        self.r = r_full[self.n_init :]
        change = float(np.max(np.abs(self.r - self.r_before))) if len(self.r) else 0.0
        deaf = plant.not_responding(cfg, self.start, self.system.info, change=change)
        if deaf:
            raise SimulationError(deaf, code=plant.NOT_RESPONDING)
        self.unsteady = plant.unsteady_start(
            self.start,
            r_before=self.r_before,
            r=self.r,
            settling_band=cfg.kpi.settling_band,
            late_span=self.t_step - round(0.9 * self.n_init) * self.h,
            y_name=cfg.system.y,
            me_hint=self.system.fmi_type == "cs" and self.system.info.supports_me,
        )
        self.infeasible, self.start_saturated = self._feasibility()
        self.z = {var: z[self.n_init :] for var, z in z_full.items()}

    def _feasibility(self) -> tuple[str | None, bool]:
        """(why the plant cannot hold this scenario's setpoints at steady state, or None;
        whether it starts saturated).

        A setpoint over the window outside what the plant holds with u at its limits (at the
        inputs before the step) cannot be reached by any controller: such a scenario does not
        test the controller's step response (a heater asked to cool). An initial setpoint out
        of reach alone leaves the scenario a step response: it starts from the steady state at
        the limiting output (``find_steady_state`` gives it), flagged start-saturated.
        """
        if self.unsteady:
            # What a still moving plant ends at says nothing of what it holds: judged by where
            # the runs at the output's limits go.
            verdict = plant.unsteady_verdict(
                self.start, self.r, y_name=self.cfg.system.y, limits=self._limits()[:2]
            )
            return verdict, False
        lo, hi = self.start.y_span
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return None, False  # not searched (u_start given): the first run has judged it
        tol = 1e-3 * max(hi - lo, 1e-9)

        def within(value: float) -> bool:
            return lo - tol <= value <= hi + tol

        unit = self.cfg.system.y
        for value, what in ((float(self.r.min()), "lowest"), (float(self.r.max()), "highest")):
            if not within(value):
                return (
                    f"the {what} setpoint {value:g} of the assessment window lies outside what "
                    f"the plant holds at steady state with the output between its limits "
                    f"({lo:g}..{hi:g} for {unit}): no controller can reach it"
                ), False
        return None, not within(self.r_before)

    @property
    def warnings(self) -> list[str]:
        """What the user should know about this scenario's runs (FMU quirks, an unreachable
        initial setpoint: a start at the output's limit), each sentence once."""
        notes = [*self.system.warnings, *self.start.warnings]
        solver = self.system.solver_note()
        if solver:
            notes.append(solver)
        if self.unsteady:
            notes.append(self.unsteady)
        if self.infeasible:
            notes.append(self.infeasible)
        return list(dict.fromkeys(notes))

    def _limits(self) -> tuple[float, float, str]:
        c = self.cfg.controller
        return float(c.get("u_min", 0.0)), float(c.get("u_max", 100.0)), self.action

    @property
    def action(self) -> str:
        """The loop's action: the config's, or for "auto" the sense the plant showed in the
        steady-state search ("reverse" when y falls with u, else "direct")."""
        stated = self.cfg.controller.get("action", "direct")
        if stated != "auto":
            return stated
        start = getattr(self, "start", None)
        return "reverse" if start is not None and start.sense < 0 else "direct"

    def _variable_pointers(self) -> dict[str, str]:
        s = self.cfg.system
        names = {"/system/y": s.y, "/system/u": s.u}
        if s.r:
            names["/system/r"] = s.r
        names.update({f"/system/inputs/{k}": k for k in s.inputs})
        names.update({f"/system/outputs/{i}": k for i, k in enumerate(s.outputs)})
        for i, d in enumerate(self.cfg.doe.disturbances):
            names[f"/doe/disturbances/{i}/variable"] = d.variable
        return names

    def simulate(
        self,
        pid: PidConfig | Controller,
        *,
        record: bool = True,
        stop_above: tuple[str, float] | None = None,
    ) -> cosim.Trajectory:
        """One closed-loop run over the assessment window, from the start state: a built-in PID
        given by its parameters (the compiled loop), or any Controller (the Python loop);
        ``stop_above`` as in ``cosim.simulate``."""
        if isinstance(pid, PidConfig) and pid.action == "auto":
            pid = dataclasses.replace(pid, action=self.action)
        controller = make_controller(pid, self.h) if isinstance(pid, PidConfig) else pid
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FmuWarning)
            return cosim.simulate(
                self.port,
                controller,
                t0=self.t_step,
                n_steps=self.n_total - self.n_init,
                h=self.h,
                r=self.r,
                z=self.z,
                inputs=self.inputs,
                start=self.start,
                r_before=self.r_before,
                record=self.cfg.system.outputs if record else (),
                stop_above=stop_above,
            )

    def kpis(self, trajectory: cosim.Trajectory) -> dict[str, float]:
        """Every KPI of a trajectory over the window (time measured from the step)."""
        c = self.cfg.controller
        return kpi.compute_kpis(
            trajectory.t,
            trajectory.r,
            trajectory.y,
            trajectory.u,
            t_step=self.t_step,
            u_min=float(c.get("u_min", 0.0)),
            u_max=float(c.get("u_max", 100.0)),
            settling_band=self.cfg.kpi.settling_band,
            r_before=self.r_before,
            u_before=self.start.u,
        )

    def step_direction(self) -> int:
        """+1 if the output has to rise to follow the setpoint (its first step, or else its
        change over the window), -1 if it has to fall."""
        first = float(self.r[0]) - self.r_before
        change = first if first != 0 else float(self.r[-1]) - self.r_before
        sign = 1 if self._limits()[2] == "direct" else -1
        return -1 if change * sign < 0 else 1

    def kick_edge(self) -> float | None:
        """The Kp above which the setpoint's first step saturates the output through the
        proportional kick alone: headroom / |step|; None if the setpoint does not jump."""
        step = abs(float(self.r[0]) - self.r_before)
        if step == 0:
            return None
        u_min, u_max, _ = self._limits()
        headroom = u_max - self.start.u if self.step_direction() > 0 else self.start.u - u_min
        return headroom / step if headroom > 0 else None

    def step_test(self, size: float = 0.2) -> tuple[cosim.Trajectory, float]:
        """The open-loop response to an output step of ``size`` of the output range from the
        steady output, towards the setpoint (away from a limit it sits on): the trajectory and
        the step in percent."""
        u_min, u_max, _ = self._limits()
        du = size * (u_max - u_min) * self.step_direction()
        u0 = self.start.u
        u1 = min(max(u0 + du, u_min), u_max)
        if abs(u1 - u0) < 0.5 * abs(du):
            u1 = min(max(u0 - du, u_min), u_max)
        return self.simulate(ConstantOutput(u1), record=False), u1 - u0

    def index_value(self, pid: PidConfig, *, limit: float | None = None) -> float:
        """The index KPI (ITAE by default) of ``pid``: the reference's objective, one simulation.

        With a ``limit``, a run whose KPI exceeds it stops there and gives a ``kpi.Partial``
        (a value above the limit, the KPI's lower bound) instead."""
        index = self.cfg.kpi.index
        stop = (index, limit) if limit is not None and math.isfinite(limit) else None
        traj = self.simulate(pid, record=False, stop_above=stop)
        if traj.abandoned is not None:
            running, done = traj.abandoned
            return kpi.Partial(running, (done - 1) / max(len(traj.t) - 1, 1))
        return kpi.integral_kpi(index, traj.t - self.t_step, traj.r - traj.y)
