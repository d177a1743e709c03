"""Controllers of the closed loop: the built-in PID (paper eq. 1) and the controller protocol.

The PID in continuous form (paper eq. 1, with the parts every real PID has)::

    u(t) = Kp * [ e(t) + 1/Ti * integral(e) dt + Td * d/dt e(t) ],   e = r - y (direct) or y - r

Discrete form implemented here (sample period Ts = m * h, m a whole number, h the communication
step; s = +1 for direct action, -1 for reverse action; j counts samples)::

    e_j   = s * (r_j - y_j)
    P_j   = Kp * e_j
    D_j   = ad * D_{j-1} - bd * s * (y_j - y_{j-1})          derivative on the measurement
            ad = Td / (Td + N * Ts),  bd = Kp * Td * N / (Td + N * Ts)
            (first-order filter Td/N, backward difference; D = 0 when Td = 0)
    v_j   = P_j + I_j + D_j                                   unlimited output
    u_j   = min(max(v_j, u_min), u_max)                       output limits (percent)
    I_{j+1} = I_j + ci * e_j + aw_j                           forward Euler, ci = Kp * Ts / Ti
            none:             aw_j = 0
            clamping:         the whole increment is skipped (I_{j+1} = I_j) while the output is
                              saturated and e_j drives it further: (v_j > u_max and e_j > 0) or
                              (v_j < u_min and e_j < 0)  (conditional integration)
            back_calculation: aw_j = bt * (u_j - v_j),  bt = Ts / Tt,
                              Tt = sqrt(Ti * Td), or Ti when Td = 0, unless given
            conditional_integration: the increment is skipped whenever the output is
                              saturated (v_j > u_max or v_j < u_min), whichever way e_j drives
    Ti = None: ci = 0 and no anti-windup; I stays at the constant bias set by reset (the manual
    reset of a P controller).

Between samples (steps k with k mod m != 0 since reset) the output is held and no state moves.

Bumpless start: ``reset(r0=, y0=, u0=)`` sets y_{-1} = y0, D_{-1} = 0 and
I_0 = u0 - Kp * e0, e0 = s * (r0 - y0), so the first output equals u0 when the first step sees
r0, y0.

Saturated start: when u0 sits at a limit and e0 drives the output beyond it (a plant the
controller cannot hold at r0, e.g. a heater off while the air is warmer than the setpoint),
the integral starts where the anti-windup scheme holds it on a real controller held at that
limit for long (the fixed point of the update above with u_j = u0, e_j = e0):

    clamping, none:           I_0 = u0 - Kp * e0            (v = u0: integration stops there;
                                                              "none" has no fixed point and
                                                              starts as clamping)
    back_calculation:         I_0 = u0 - Kp * e0 * (1 - Tt / Ti)   (ci * e0 = bt * (v - u0))
    conditional_integration:  I_0 = u0                      (frozen since the output reached
                                                              the limit from a steady state)

so a setpoint step that brings e to e1 gives a first output of u0 + Kp * (e1 - e0) (clamping),
u0 + Kp * (e1 - e0 * (1 - Tt/Ti)) (back-calculation) or u0 + Kp * e1 (conditional
integration), each clamped into the limits.

The compiled inner loop (``assessment.loop.native``) runs the same equations in C on the coefficients
of :meth:`PidController.coefficients`, in the same order of operations, so both give the same
trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

ANTI_WINDUP = ("clamping", "back_calculation", "conditional_integration", "none")

#: The scheme of the built-in PID when the config names none.
DEFAULT_ANTI_WINDUP = "clamping"

_MODES = {"none": 0, "clamping": 1, "back_calculation": 2, "conditional_integration": 3}
ACTIONS = ("direct", "reverse")


@runtime_checkable
class Controller(Protocol):
    """What the master loop needs of a controller: a bumpless reset and one step per exchange."""

    def reset(self, *, r0: float, y0: float, u0: float) -> None:
        """Prepare a run that starts at setpoint r0, measurement y0 and output u0 (percent)."""
        ...

    def step(self, t: float, r: float, y: float, z: dict[str, float]) -> float:
        """The output u (percent) for time t (s), setpoint r, measurement y, disturbances z."""
        ...


@dataclass(frozen=True)
class PidCoefficients:
    """The per-sample coefficients of the discrete PID (see the module docstring).

    kp (%/K), ci = Kp*Ts/Ti (%/(K)) or 0, ad (1), bd (%/K), bt = Ts/Tt (1), u_min/u_max (%),
    sign (+1 direct, -1 reverse), anti_windup (0 none, 1 clamping, 2 back_calculation,
    3 conditional_integration),
    ratio m = Ts/h (steps per sample).
    """

    kp: float
    ci: float
    ad: float
    bd: float
    bt: float
    u_min: float
    u_max: float
    sign: float
    anti_windup: int
    ratio: int


@dataclass
class PidState:
    """The moving part of the PID: integral I (%), filtered derivative D (%), the previous
    sampled measurement y_prev (K), the held output (%), steps since reset."""

    integral: float = 0.0
    derivative: float = 0.0
    y_prev: float = 0.0
    u_hold: float = 0.0
    counter: int = 0


class PidController:
    """The built-in PID of paper eq. (1) in discrete form; equations in the module docstring.

    kp: proportional gain Kp (%/K, > 0); ti: integral time Ti (s) or None for no integral action;
    td: derivative time Td (s, >= 0); h: communication step (s); u_min/u_max: output limits (%);
    action: "direct" (e = r - y) or "reverse" (e = y - r); anti_windup: "clamping",
    "back_calculation", "conditional_integration" or "none"; tracking_time: Tt (s) of back-calculation, None derives it;
    derivative_filter: N of the filter time constant Td/N; sample_time: Ts (s), a whole multiple
    of h, None = h.
    """

    def __init__(
        self,
        kp: float,
        ti: float | None,
        td: float = 0.0,
        *,
        h: float,
        u_min: float = 0.0,
        u_max: float = 100.0,
        action: str = "direct",
        anti_windup: str = DEFAULT_ANTI_WINDUP,
        tracking_time: float | None = None,
        derivative_filter: float = 10.0,
        sample_time: float | None = None,
    ):
        _check_gains(kp, ti, td, h)
        _check_options(u_min, u_max, action, anti_windup, derivative_filter, tracking_time)
        ratio = _sample_ratio(sample_time, h)
        self.kp, self.ti, self.td, self.h = float(kp), ti, float(td), float(h)
        self.u_min, self.u_max = float(u_min), float(u_max)
        self.action, self.anti_windup = action, anti_windup
        self.derivative_filter = float(derivative_filter)
        self.sample_time = ratio * self.h
        if tracking_time is None and ti is not None:
            tracking_time = math.sqrt(ti * td) if td > 0 else ti
        self.tracking_time = tracking_time
        self._c = self._make_coefficients(ratio)
        self.state = PidState()

    def _make_coefficients(self, ratio: int) -> PidCoefficients:
        ts, td, n = self.sample_time, self.td, self.derivative_filter
        ci = self.kp * ts / self.ti if self.ti is not None else 0.0
        if td > 0:
            ad = td / (td + n * ts)
            bd = self.kp * td * n / (td + n * ts)
        else:
            ad = bd = 0.0
        mode = _MODES[self.anti_windup]
        if self.ti is None:
            mode = 0  # a constant bias has nothing to wind up
        bt = ts / self.tracking_time if mode == 2 else 0.0
        return PidCoefficients(
            kp=self.kp,
            ci=ci,
            ad=ad,
            bd=bd,
            bt=bt,
            u_min=self.u_min,
            u_max=self.u_max,
            sign=1.0 if self.action == "direct" else -1.0,
            anti_windup=mode,
            ratio=ratio,
        )

    @property
    def coefficients(self) -> PidCoefficients:
        """The per-sample coefficients (for the compiled loop)."""
        return self._c

    def reset(self, *, r0: float, y0: float, u0: float) -> None:
        """Bumpless start: the first step at (r0, y0) returns u0 (clamped into the limits); at
        a saturated start the integral of the scheme held at that limit (module docstring)."""
        c = self._c
        u0 = min(max(float(u0), c.u_min), c.u_max)
        self.state = PidState(
            integral=self.start_integral(u0, c.sign * (r0 - y0)),
            derivative=0.0,
            y_prev=float(y0),
            u_hold=u0,
            counter=0,
        )

    def start_integral(self, u0: float, e0: float) -> float:
        """I_0 of a start at output u0 (inside the limits) with error e0 (module docstring)."""
        c = self._c
        saturated = (u0 <= c.u_min and e0 < 0.0) or (u0 >= c.u_max and e0 > 0.0)
        if not saturated or c.ci == 0.0:
            return u0 - c.kp * e0
        if c.anti_windup == 2:
            return u0 - c.kp * e0 * (1.0 - self.tracking_time / self.ti)
        if c.anti_windup == 3:
            return u0
        return u0 - c.kp * e0

    def step(self, t: float, r: float, y: float, z: dict[str, float] | None = None) -> float:
        """Output u (%) for setpoint r and measurement y (t and z are not used by a PID)."""
        c, s = self._c, self.state
        k = s.counter
        s.counter = k + 1
        if k % c.ratio != 0:
            return s.u_hold
        e = c.sign * (r - y)
        d = c.ad * s.derivative - c.bd * (c.sign * (y - s.y_prev))
        v = c.kp * e + s.integral + d
        u = v
        if u > c.u_max:
            u = c.u_max
        elif u < c.u_min:
            u = c.u_min
        if c.anti_windup == 1:
            if not ((v > c.u_max and e > 0.0) or (v < c.u_min and e < 0.0)):
                s.integral = s.integral + c.ci * e
        elif c.anti_windup == 2:
            s.integral = s.integral + c.ci * e + c.bt * (u - v)
        elif c.anti_windup == 3:
            if c.u_min <= v <= c.u_max:
                s.integral = s.integral + c.ci * e
        else:
            s.integral = s.integral + c.ci * e
        s.derivative = d
        s.y_prev = y
        s.u_hold = u
        return u


def _check_gains(kp: float, ti: float | None, td: float, h: float) -> None:
    if not (kp > 0 and math.isfinite(kp)):
        raise ValueError(f"kp must be a finite number > 0, got {kp}")
    if ti is not None and not (ti > 0 and math.isfinite(ti)):
        raise ValueError(f"ti must be > 0 or None, got {ti}")
    if not (td >= 0 and math.isfinite(td)):
        raise ValueError(f"td must be >= 0, got {td}")
    if not h > 0:
        raise ValueError(f"h must be > 0, got {h}")


def _check_options(
    u_min: float,
    u_max: float,
    action: str,
    anti_windup: str,
    derivative_filter: float,
    tracking_time: float | None,
) -> None:
    if not u_max > u_min:
        raise ValueError(f"u_max ({u_max}) must be above u_min ({u_min})")
    if action not in ACTIONS:
        raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
    if anti_windup not in ANTI_WINDUP:
        raise ValueError(f"anti_windup must be one of {ANTI_WINDUP}, got {anti_windup!r}")
    if not derivative_filter > 0:
        raise ValueError(f"derivative_filter must be > 0, got {derivative_filter}")
    if tracking_time is not None and not tracking_time > 0:
        raise ValueError(f"tracking_time must be > 0 or None, got {tracking_time}")


def _sample_ratio(sample_time: float | None, h: float) -> int:
    """Communication steps per sample of the controller (1 without a sample time)."""
    ratio = 1 if sample_time is None else round(sample_time / h)
    if ratio < 1 or abs(ratio * h - (h if sample_time is None else sample_time)) > 1e-9 * h:
        raise ValueError(
            f"sample_time ({sample_time} s) must be a whole multiple of the step h ({h} s)"
        )
    return ratio


class ConstantOutput:
    """An open loop: the same output at every step (the step test of the plant)."""

    def __init__(self, u: float):
        self.u = float(u)

    def reset(self, *, r0: float, y0: float, u0: float) -> None:
        pass

    def step(self, t: float, r: float, y: float, z: dict[str, float] | None = None) -> float:
        return self.u
