"""A first-order-plus-dead-time model of the plant from an open-loop step test, and tuning rules
that turn it into PID gains: the starting points of the reference optimisation.

The model, G(s) = K exp(-L s) / (T s + 1), comes from the two-point method (Smith): the times at
which the response reaches 28.3 % and 63.2 % of its final change give T = 1.5 (t63 - t28) and
L = t63 - T. The rules are the classic ones for a FOPDT plant:

- ITAE-optimal for a setpoint step (Rovira, Murrill and Smith), PID:
  Kp = 0.965/K (L/T)^-0.85, Ti = T / (0.796 - 0.1465 L/T), Td = 0.308 T (L/T)^0.929
- the same for a PI: Kp = 0.586/K (L/T)^-0.916, Ti = T / (1.03 - 0.165 L/T)
- SIMC (Skogestad) PI with the closed-loop time constant set to L:
  Kp = T / (2 K L), Ti = min(T, 8 L)

The rules are fitted for 0.1 <= L/T <= 1; outside, their gains are only a start, which is all
the optimiser asks of them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FopdtModel:
    """K (units of y per % of output, signed), T and L (s)."""

    gain: float
    time_constant: float
    dead_time: float

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in dataclasses.asdict(self).items()}


def fit_step_response(t: np.ndarray, y: np.ndarray, du: float) -> FopdtModel | None:
    """The FOPDT model of a response ``y`` (from its value at t[0]) to an output step ``du`` at
    t[0]; None if it does not move or does not reach 63.2 % of its last value."""
    t = np.asarray(t, dtype=float) - float(t[0])
    dy = np.asarray(y, dtype=float) - float(y[0])
    final = float(dy[-1])
    if du == 0 or not math.isfinite(final) or abs(final) <= 1e-9 * max(1.0, abs(float(y[0]))):
        return None
    frac = dy / final
    t28, t63 = _crossing(t, frac, 0.283), _crossing(t, frac, 0.632)
    if t28 is None or t63 is None:
        return None
    h = float(t[1]) if len(t) > 1 else 1.0
    time_constant = max(1.5 * (t63 - t28), h)
    dead_time = max(t63 - time_constant, h)
    return FopdtModel(gain=final / du, time_constant=time_constant, dead_time=dead_time)


@dataclass(frozen=True)
class PlantFit:
    """What the step test tells: a model to start the search from, or why none is trusted
    (``reason``: a sentence; the model is then left out, never reported)."""

    model: FopdtModel | None
    reason: str | None = None

    @property
    def reliable(self) -> bool:
        return self.model is not None and self.reason is None

    def to_dict(self) -> dict:
        if self.reliable:
            return {**self.model.to_dict(), "reliable": True}
        return {"reliable": False, "reason": self.reason}


#: A response that still changes by more than this fraction of its size over the last 10 %
#: of the test has not settled: its "final" value, hence the gain, is not yet known.
SETTLED = 0.05


def identify_step_response(
    t: np.ndarray,
    y: np.ndarray,
    du: float,
    *,
    y_free: np.ndarray | None = None,
    sense: int | None = None,
) -> PlantFit:
    """The FOPDT model of an output step ``du`` at t[0] (response ``y``), with the plant's own
    motion separated and the fit checked.

    y_free: the plant's run over the same times with the output held where it was (shape of
    ``y``), subtracted from y (superposition: exact for a linear plant), when the plant was not
    steady at t[0]. sense: the direction y moves with u in the plant's other open-loop runs
    (+1, -1; 0 when it did not move there; None: not known, not checked). The fit is refused when the plant did not
    respond, the response does not fit, its gain has the other sign than ``sense``, or it had
    not settled by the end of the test.
    """
    y = np.asarray(y, dtype=float)
    if y_free is not None:
        y = y - (np.asarray(y_free, dtype=float) - float(y_free[0]))
    if sense == 0:
        return PlantFit(None, "y does not respond to u in the open-loop runs at u_min and u_max")
    model = fit_step_response(t, y, du)
    if model is None:
        return PlantFit(None, "the step response does not move, or does not reach 63.2 % of it")
    if sense is not None and (model.gain > 0) != (sense > 0):
        return PlantFit(
            None,
            f"the fitted gain {model.gain:+.3g} has the other sign than the plant's response "
            "between u_min and u_max: the step test shows something else than the step",
        )
    dy = y - y[0]
    late = round(0.9 * (len(dy) - 1))
    tail = abs(float(dy[-1] - dy[late]))
    if tail > SETTLED * abs(float(dy[-1])):
        return PlantFit(
            None,
            f"the step response still changes by {100 * tail / abs(float(dy[-1])):.0f} % of "
            f"its size over the last 10 % of the test ({float(t[-1] - t[0]):g} s): it had not "
            "settled, so its gain is not known",
        )
    return PlantFit(model)


def _crossing(t: np.ndarray, frac: np.ndarray, level: float) -> float | None:
    above = np.nonzero(frac >= level)[0]
    if len(above) == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(t[0])
    f0, f1 = frac[i - 1], frac[i]
    return float(t[i - 1] + (level - f0) * (t[i] - t[i - 1]) / (f1 - f0))


def rule_gains(model: FopdtModel) -> dict[str, tuple[float, float, float]]:
    """(Kp, Ti, Td) of each rule for ``model``, Kp positive (the action takes the sign)."""
    k, t, dead = abs(model.gain), model.time_constant, model.dead_time
    ratio = dead / t
    return {
        "itae-pid": (
            0.965 / k * ratio**-0.85,
            t / max(0.796 - 0.1465 * ratio, 0.05),
            0.308 * t * ratio**0.929,
        ),
        "itae-pi": (0.586 / k * ratio**-0.916, t / max(1.03 - 0.165 * ratio, 0.05), 0.0),
        "simc-pi": (t / (2.0 * k * dead), min(t, 8.0 * dead), 0.0),
    }
