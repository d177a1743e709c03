"""An FMU bound to the loop: :class:`BoundFmu`, what ``FmuSystem.bind`` gives, is the FMU
layer's side of the loop's port (:class:`assessment.loop.port.LoopPort`), and :class:`FmuRun`
the link of one run.

It maps the loop's signals onto the FMU's variables (u * u_scale to the u input, r to the
setpoint input if the FMU has one, y and the recorded outputs by name), begins a run (the FMU
initialised at t0, or restored to a saved point; a stop time declared before the run's end
warned of once), saves the point a run ended at, and gives each run the raw calls of the Python
loop or the handles of the compiled one and the failures of its steps with the inputs of the
failing step. Value references, the Float64 fast path and the FMU's time stay here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any

from assessment.fmi.fmu_fmi import TERMINATED
from assessment.fmi.fmu_log import status_name

if TYPE_CHECKING:
    import numpy as np

    from assessment.errors import SimulationError
    from assessment.fmi.fmu import Bus, FmuState, FmuSystem
    from assessment.loop.port import StepInputs


class BoundFmu:
    """An FmuSystem bound to the loop by its Bus: a :class:`~assessment.loop.port.LoopPort`."""

    def __init__(self, system: FmuSystem, bus: Bus):
        self._system, self._bus = system, bus
        self.u_scale = bus.u_scale
        self.setpoint_input = bus.r is not None

    def begin(
        self,
        *,
        t0: float,
        t_end: float,
        inputs: Mapping[str, float],
        z_names: Iterable[str],
        record: Iterable[str],
        inputs_at: Callable[[int], StepInputs],
        u: float = 0.0,
        r: float = 0.0,
        state: FmuState | None = None,
    ) -> FmuRun:
        system, bus = self._system, self._bus
        system.warn_horizon(t_end)
        if state is not None:
            if abs(state.time - t0) > 1e-9 * max(1.0, abs(t0)):
                raise ValueError(
                    f"the run starts at t0 = {t0} s but the saved point is at {state.time} s"
                )
            system.set_state(state)
            if inputs:
                system.set_inputs(inputs)
        else:
            values = dict(inputs)
            values[bus.u] = u * bus.u_scale
            if bus.r:
                values[bus.r] = r
            system.initialize(t0=t0, inputs=values)
        return FmuRun(system, bus, tuple(z_names), tuple(record), inputs_at)

    def save(self, *, replay: Callable[[], Any]) -> FmuState:
        return self._system.get_state(replay=replay)

    def note(self, text: str) -> None:
        self._system.warnings.append(text)


class FmuRun:
    """One run's link to the FMU, a :class:`~assessment.loop.port.RunLink`: it holds the
    instance of the moment it was taken."""

    def __init__(
        self,
        system: FmuSystem,
        bus: Bus,
        z_names: tuple[str, ...],
        record: tuple[str, ...],
        inputs_at: Callable[[int], StepInputs],
    ):
        self._system, self._bus, self._z_names = system, bus, z_names
        self._inputs = (bus.u,) + ((bus.r,) if bus.r else ()) + z_names
        self._outputs = (bus.y,) + record
        self._inputs_at = inputs_at

    def output(self) -> float:
        return self._system.get_value(self._bus.y)

    def steps(self) -> tuple[Any, Any, Callable[[], int], Callable[[], int], Callable]:
        # Raw FMI closures: the per-step cost of the Python loop is what it adds to them.
        system = self._system
        port_in, port_out = system.port(self._inputs), system.port(self._outputs)
        write, read = port_in.fast()[0], port_out.fast()[1]
        return port_in.values, port_out.values, write, read, system.stepper()

    def native(self) -> tuple[tuple[int, int, int, int, int], np.ndarray, np.ndarray] | None:
        # The compiled loop exchanges Float64 only and steps co-simulation only; other ports
        # (Float32, integers) and model exchange run in Python.
        system = self._system
        if system.fmi_type != "cs" or not system.all_float64(self._inputs + self._outputs):
            return None
        vr_in, vr_out = (
            system.value_references(self._inputs),
            system.value_references(self._outputs),
        )
        return system.native_handles(), vr_in, vr_out

    def failure(
        self, what: str, t: float, *, step: int, status: int | None = None
    ) -> SimulationError:
        if status == TERMINATED:
            what = "the FMU requested termination"
        elif status is not None:
            what = what.format(status=status_name(status))
        return self._system.failure(what, t, step=step, inputs_at=self._describe)

    def _describe(self, k: int) -> str:
        """The inputs of step k as a phrase (u as the loop gave it and as the FMU got it)."""
        u, r, z = self._inputs_at(k)
        bus = self._bus
        shown = [f"u = {u:.6g} %"]
        if bus.u_scale != 1:
            shown[0] += f" ({bus.u} = {u * bus.u_scale:.6g})"
        if bus.r:
            shown.append(f"{bus.r} = {r:.6g}")
        shown += [f"{name} = {zj:.6g}" for name, zj in zip(self._z_names, z, strict=True)]
        return ", ".join(shown)

    def finish(self, t: float) -> None:
        self._system.time = t
