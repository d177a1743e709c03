"""A setpoint step in closed loop with the engine's PID and master loop, for the model tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import models
from assessment.fmi import fmu
from assessment.loop import cosim
from assessment.loop.controllers import PidController


@dataclass(frozen=True)
class StepResponse:
    """Time since the step (s), y, u (%), r, and the recorded outputs, shape (n+1,) each."""

    tau: np.ndarray
    y: np.ndarray
    u: np.ndarray
    r: float
    step: float
    outputs: dict[str, np.ndarray]

    @property
    def error_at_end(self) -> float:
        """r - y at the end (K)."""
        return float(self.r - self.y[-1])

    @property
    def settling_time(self) -> float:
        """Last time (s) outside the 5 % band around r; inf if still outside at the end."""
        outside = np.abs(self.r - self.y) > 0.05 * abs(self.step)
        if outside[-1]:
            return float("inf")
        idx = np.nonzero(outside)[0]
        return float(self.tau[idx[-1] + 1]) if len(idx) else 0.0

    @property
    def overshoot(self) -> float:
        """Percent of the step beyond r in the step's direction (0 if none)."""
        beyond = (self.y - self.r) * np.sign(self.step)
        return float(max(0.0, beyond.max()) / abs(self.step) * 100.0)

    @property
    def itae(self) -> float:
        """ITAE over the response, K s^2 (trapezoid)."""
        return float(np.trapezoid(self.tau * np.abs(self.r - self.y), self.tau))


def step_response(
    model: str,
    *,
    y: str,
    u: str,
    r0: float,
    r1: float,
    kp: float,
    ti: float,
    parameters: dict,
    inputs: dict,
    duration: float = 1800.0,
    h: float = 1.0,
    record: tuple[str, ...] = (),
) -> StepResponse:
    """Start at the steady state for r0 (the u that holds y = r0, found by the engine), then
    step the setpoint to r1 and run ``duration`` s with the PI (Kp %/K, Ti s)."""
    system = fmu.open_system(models.fmu_path(model), parameters=parameters)
    plant = system.bind(y=y, u=u)
    t0 = 60.0  # the models start in steady state: a short initialization run suffices
    start = cosim.find_steady_state(
        plant,
        y_target=r0,
        u_min=0.0,
        u_max=100.0,
        action="direct",
        inputs=inputs,
        t_end=t0,
        h=h,
    )
    n = int(round(duration / h)) + 1
    # r[0] is the setpoint the controller held so far: it starts bumpless and meets the step
    # at the next sample, as a running controller would.
    r = np.full(n + 1, r1)
    r[0] = r0
    traj = cosim.simulate(
        plant,
        PidController(kp, ti, h=h),
        t0=t0,
        n_steps=n,
        h=h,
        r=r,
        inputs=inputs,
        start=start,
        record=record,
    )
    return StepResponse(
        tau=traj.t[1:] - traj.t[1],
        y=traj.y[1:],
        u=traj.u[1:],
        r=r1,
        step=r1 - r0,
        outputs={k: v[1:] for k, v in traj.outputs.items()},
    )
