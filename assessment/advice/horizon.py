"""How far the summary's longer runs may go: the stop time the FMU declares bounds the
horizons of the holdout (and of any other re-simulation that runs longer than the DOE) when
the FMU refuses to run past it.

Most FMUs run on past the stop time of their default experiment (a default, not a limit), so a
declared stop time alone shortens nothing: one probe in a child process initialises the FMU a
step before it and steps across (:func:`assessment.fmi.fmu.probe_stop_time`), once per FMU and
config in a process. Should the FMU refuse, a longer horizon is cut back to the stop time, on
the communication grid, and the note says so; a horizon that leaves no window after the
initialization says why its points cannot be tested.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

from assessment.config.loading import Config
from assessment.errors import LoopcheckError
from assessment.fmi import fmu
from assessment.fmi.fmu_description import describe_model

_REFUSALS: dict[tuple, str | None] = {}


@dataclass(frozen=True)
class Horizon:
    """A run's length after the bound: ``time`` (s, from the start, as simulation.time),
    ``note`` (why it was shortened, or why it cannot run; None when untouched) and ``usable``
    (False when no window is left after the initialization)."""

    time: float
    note: str | None = None
    usable: bool = True


def declared_stop(cfg: Config) -> float | None:
    """The stop time of the FMU's default experiment (s), or None."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            info = describe_model(cfg.system.resolve_fmu())
    except (LoopcheckError, OSError):
        return None
    return info.default_experiment.stop_time


def refusal(cfg: Config) -> str | None:
    """What the FMU says when run across its declared stop time, or None when it runs on
    (or declares none)."""
    s = cfg.system
    key = (
        str(s.resolve_fmu()),
        s.fmi_type,
        repr(sorted(s.parameters.items())),
        cfg.simulation.step,
    )
    if key not in _REFUSALS:
        err = fmu.probe_stop_time(
            s.resolve_fmu(),
            step=cfg.simulation.step,
            fmi_type=s.fmi_type,
            parameters=dict(s.parameters),
            inputs=dict(s.inputs),
        )
        _REFUSALS[key] = None if err is None else err.message
    return _REFUSALS[key]


def bounded(cfg: Config, time: float, *, what: str) -> Horizon:
    """A horizon of ``time`` s (from the start, initialization included) for runs of ``what``
    ("the holdout"), within the FMU's declared stop time if it refuses to run past it."""
    stop = declared_stop(cfg)
    if stop is None or time <= stop * (1 + 1e-12):
        return Horizon(time)
    said = refusal(cfg)
    if said is None:
        return Horizon(time)
    sim = cfg.simulation
    n = math.floor((stop - sim.initialization_time) / sim.step + 1e-9)
    name = cfg.system.resolve_fmu().name
    if n < 1:
        return Horizon(
            time,
            f"{what} cannot be tested: {name} runs only to its declared stop time of {stop:g} "
            f"s, which leaves no window after the initialization of "
            f"{sim.initialization_time:g} s ({said})",
            usable=False,
        )
    shortened = sim.initialization_time + n * sim.step
    return Horizon(
        shortened,
        f"{what} runs to {shortened:g} s instead of {time:g} s: {name} refuses to run past its "
        f"declared stop time of {stop:g} s ({said})",
    )
