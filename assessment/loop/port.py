"""The loop's one view of the controlled system: :class:`LoopPort`, all that the closed loop,
the steady-state search and holding an output ask of the system, and the :class:`RunLink` of
each run.

The loop speaks of its own signals: the output u (%), the setpoint r, the disturbances z and the
recorded outputs by their names, y. A port begins a run (initialised at t0, or restored to a
saved point), hands the run a link to step it, saves the point a run ended at and keeps the
loop's notes for the user; what the signals are in the system (its variables, their types and
references, the fast calls, the system's clock) stays behind it. The FMU layer hands one out:
:meth:`assessment.fmi.fmu.FmuSystem.bind`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, MutableSequence
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    import numpy as np

    from assessment.errors import SimulationError

#: The inputs of one step as the loop gives them: (u in %, r, the disturbances in order).
StepInputs = tuple[float, float, list[float]]


class SavedPoint(Protocol):
    """A point a run ended at, to start later runs from: ``time`` (s)."""

    time: float


class RunLink(Protocol):
    """One run's link to the system, taken when the run begins."""

    def output(self) -> float:
        """y now."""
        ...

    def steps(
        self,
    ) -> tuple[
        MutableSequence[float],
        MutableSequence[float],
        Callable[[], int],
        Callable[[], int],
        Callable[[float, float], int],
    ]:
        """(input values, output values, write, read, step) for the Python loop: ``write()``
        sends the input values (u * u_scale, r when the system takes it, the disturbances),
        ``read()`` fills the output values (y, the recorded outputs), ``step(t, h)`` advances
        from t to t + h (s); each returns a status, above 1 when it failed."""
        ...

    def native(self) -> tuple[tuple[int, ...], np.ndarray, np.ndarray] | None:
        """What the compiled loop is handed as it is: (the system's calls, the inputs' and the
        outputs' references); None when the compiled loop cannot run this system."""
        ...

    def failure(
        self, what: str, t: float, *, step: int, status: int | None = None
    ) -> SimulationError:
        """The error of a run failing at time t (s) in ``step``, naming the inputs of that
        step; ``{status}`` in ``what`` names the ``status`` the failing call returned."""
        ...

    def finish(self, t: float) -> None:
        """The run is over at t (s): the system is there."""
        ...


class LoopPort(Protocol):
    """The controlled system as the loop sees it.

    ``u_scale``: what the system's input receives per % of u; ``setpoint_input``: whether the
    system takes the setpoint r as an input too.
    """

    u_scale: float
    setpoint_input: bool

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
        state: SavedPoint | None = None,
    ) -> RunLink:
        """Begin a run from t0 to t_end (s) that writes u, r and the disturbances ``z_names``
        at every step and reads y and ``record``: restored to the saved point ``state`` (at t0,
        else ValueError) with the constant ``inputs`` set, or without one initialised at t0
        with the ``inputs``, the output u (%) and the setpoint r. ``inputs_at(k)`` gives the
        inputs of step k, which the failure of a step names."""
        ...

    def save(self, *, replay: Callable[[], Any]) -> SavedPoint:
        """The point the last run ended at (``replay`` runs to it again, should the system not
        keep it)."""
        ...

    def note(self, text: str) -> None:
        """Keep a sentence for the user among the system's warnings."""
        ...
