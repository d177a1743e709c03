"""The master loop: closed-loop co-simulation of a controller with the system FMU, through the
loop's port onto it (:class:`assessment.loop.port.LoopPort`: begin a run, step it, save its end).

Every communication step k (time t_k = t0 + k*h from the integer counter, never accumulated):
the controller computes u[k] from y[k] and r[k]; all FMU inputs (u*u_scale, r if the FMU takes
it, the disturbances z) are set in one call; the FMU steps from t_k to t_k + h; all outputs
(y and the recorded ones) are read in one call. u[k] is applied over [t_k, t_k+1]; after the
last step u[n] is computed from y[n] too, so every series has n + 1 values.

With the built-in PidController and a co-simulation FMU the loop runs compiled
(``assessment.loop.native``, the same equations in C); otherwise, or without gcc, in Python. Both
give the same trajectory.

Before the assessment window the system runs open loop for the initialisation time to a
quasi-steady state (:func:`find_steady_state`): the constant u that makes y(t_end) equal the
initial setpoint, found by Brent's method (:func:`assessment.loop.brent.brentq`) since y(t_end) is
monotone in u. That point is saved and every run of the scenario (the tested controller and
each reference PID) starts from it, bumpless.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from assessment.errors import SimulationError
from assessment.loop import native as _native
from assessment.loop.brent import brentq
from assessment.loop.controllers import Controller, PidController
from assessment.loop.port import LoopPort, RunLink, SavedPoint, StepInputs

_REASONS = {
    _native.DO_STEP: "doStep returned {status}",
    _native.SET: "setting the inputs returned {status}",
    _native.GET: "reading the outputs returned {status}",
    _native.NOT_FINITE: "the output y is not a finite number (diverged?)",
    _native.TERMINATED: "the FMU requested termination",
}


@dataclass
class Trajectory:
    """One run: t (s), y, r, u (%), each shape (n+1,); z: disturbance name -> (n+1,);
    outputs: recorded FMU variable -> (n+1,). u[k] was computed from y[k], r[k] and applied
    over [t[k], t[k+1]]."""

    t: np.ndarray
    y: np.ndarray
    r: np.ndarray
    u: np.ndarray
    z: dict[str, np.ndarray] = field(default_factory=dict)
    outputs: dict[str, np.ndarray] = field(default_factory=dict)
    #: A run stopped by ``stop_above``: the running KPI when it stopped (above the limit) and
    #: the samples computed; the series hold only those first samples then. None: ran to the end.
    abandoned: tuple[float, int] | None = None

    def to_dict(self) -> dict:
        """JSON-ready: lists of floats."""
        return {
            "t": self.t.tolist(),
            "y": self.y.tolist(),
            "r": self.r.tolist(),
            "u": self.u.tolist(),
            "z": {k: v.tolist() for k, v in self.z.items()},
            "outputs": {k: v.tolist() for k, v in self.outputs.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> Trajectory:
        arr = lambda x: np.asarray(x, dtype=float)  # noqa: E731
        return cls(
            t=arr(d["t"]),
            y=arr(d["y"]),
            r=arr(d["r"]),
            u=arr(d["u"]),
            z={k: arr(v) for k, v in d.get("z", {}).items()},
            outputs={k: arr(v) for k, v in d.get("outputs", {}).items()},
        )


@dataclass
class SteadyState:
    """The quasi-steady point at the end of the initialisation run.

    u: the constant output (%) held from t0; y: y at t_end (K); reachable: whether y_target
    lies within [y(u_min), y(u_max)] (else u is the nearer limit); state: the saved FMU point at
    t_end; t: t_end (s); drift: y(t_end) - y at 90 % of the run (K), large when not yet steady;
    nfev: initialisation runs spent; warnings: sentences for the user; y_span: (low, high) y
    at t_end with u held at u_min and at u_max, what the plant can hold at these inputs (K);
    sense: +1 when y(t_end) rises with u between those runs, -1 when it falls, 0 when it does
    not move (or was not searched); swing: max - min of y over the last 10 % of the run (K),
    large when it oscillates.
    """

    u: float
    y: float
    reachable: bool
    state: SavedPoint | None
    t: float = 0.0
    y_target: float = math.nan
    drift: float = 0.0
    nfev: int = 0
    warnings: list[str] = field(default_factory=list)
    y_span: tuple[float, float] = (-math.inf, math.inf)
    sense: int = 0
    swing: float = 0.0
    #: (y(t_end), drift) of the runs with u held at u_min and at u_max (what the plant does at
    #: the output's limits; NaN when not searched).
    at_limits: tuple[tuple[float, float], tuple[float, float]] = (
        (math.nan, math.nan),
        (math.nan, math.nan),
    )


def _steps(t0: float, t_end: float, h: float) -> int:
    n = round((t_end - t0) / h)
    if n < 0 or abs(t0 + n * h - t_end) > 1e-9 * max(1.0, abs(t_end)):
        raise ValueError(f"the span {t0}..{t_end} s is not a whole number of steps of {h} s")
    return n


def _native_binding(link: RunLink, controller: Controller | None, native: bool | None):
    """What the compiled loop is handed to run this one (see ``RunLink.native``), or None: the
    Python loop runs it."""
    if native is False:
        return None
    if controller is not None and not isinstance(controller, PidController):
        return None
    binding = link.native()
    return binding if binding is not None and _native.load() is not None else None


# --------------------------------------------------------------------------- loops


class _Arrays:
    """The series of one run in one preallocated buffer (one address to take, not ten):
    r, y, u (n+1 each), z (n_z, n+1), extra (n_rec, n+1), then the input buffer (u * scale,
    r if ``with_r``, z) and the output buffer (y, the recorded outputs)."""

    def __init__(
        self,
        port: LoopPort,
        n: int,
        r: np.ndarray,
        z: Mapping[str, np.ndarray],
        record: Iterable[str],
    ):
        self.n = n
        self.z_names = list(z)
        self.record = list(record)
        self.scale, self.with_r = port.u_scale, port.setpoint_input
        self.n_in = 1 + int(self.with_r) + len(self.z_names)
        self.n_out = 1 + len(self.record)
        m, nz, nr = n + 1, len(self.z_names), len(self.record)
        # NaN until written: a run stopped early (abandoned) leaves its later samples unknown,
        # not whatever the memory held.
        self.buf = np.full((3 + nz + nr) * m + self.n_in + self.n_out, np.nan)
        self.r = self.buf[:m]
        self.y = self.buf[m : 2 * m]
        self.u = self.buf[2 * m : 3 * m]
        self.z = self.buf[3 * m : (3 + nz) * m].reshape(nz, m)
        self.extra = self.buf[(3 + nz) * m : (3 + nz + nr) * m].reshape(nr, m)
        r = np.asarray(r, dtype=np.float64)
        if r.shape != (m,):
            raise ValueError(f"r must have shape ({m},), got {r.shape}")
        self.r[:] = r
        for j, name in enumerate(self.z_names):
            zj = np.asarray(z[name], dtype=np.float64)
            if zj.shape != (m,):
                raise ValueError(f"z['{name}'] must have shape ({m},), got {zj.shape}")
            self.z[j] = zj
        self.u_now = self.u  # where the running loop keeps u (the Python loop: a list)

    def step_inputs(self, k: int) -> StepInputs:
        """The inputs of step k (kept within the run): u (%) as the loop gave it, r, z."""
        k = min(max(k, 0), self.n)
        return float(self.u_now[k]), float(self.r[k]), [float(zj) for zj in self.z[:, k]]

    def addresses(self) -> dict[str, int]:
        """C addresses of the segments, for the compiled loop."""
        base, m, f = self.buf.ctypes.data, self.n + 1, 8
        nz, nr = len(self.z_names), len(self.record)
        end = (3 + nz + nr) * m
        return {
            "r": base,
            "y": base + m * f,
            "u": base + 2 * m * f,
            "z": base + 3 * m * f,
            "extra": base + (3 + nz) * m * f,
            "in_buf": base + end * f,
            "out_buf": base + (end + self.n_in) * f,
        }


def _run_native(
    binding: tuple,
    link: RunLink,
    a: _Arrays,
    pid: PidController | None,
    t0: float,
    h: float,
    stop: tuple[str, float] | None = None,
) -> tuple[float, int] | None:
    lib = _native.load()
    handles, vr_in, vr_out = binding
    ad = a.addresses()
    fmu = _native.Fmu(*handles)
    if pid is not None:
        c, s = pid.coefficients, pid.state
        c_pid = _native.Pid(
            c.kp, c.ci, c.ad, c.bd, c.bt, c.u_min, c.u_max, c.sign, c.anti_windup, c.ratio, 1,
            s.integral, s.derivative, s.y_prev, s.u_hold, s.counter,
        )  # fmt: skip
    else:
        c_pid = _native.Pid(ratio=1, enabled=0)
    io = _native.Io(
        a.n, t0, h, a.scale,
        a.n_in, vr_in.ctypes.data, int(a.with_r), len(a.z_names), ad["r"], ad["z"],
        a.n_out, vr_out.ctypes.data, ad["y"], ad["u"], ad["extra"], ad["in_buf"],
        ad["out_buf"], _native.KPI_CODES[stop[0]] if stop else 0, stop[1] if stop else 0.0,
    )  # fmt: skip
    res = _native.Result()
    reason = lib.loopcheck_run(
        ctypes.byref(fmu), ctypes.byref(c_pid), ctypes.byref(io), ctypes.byref(res)
    )
    if pid is not None:
        s = pid.state
        s.integral, s.derivative = c_pid.integral, c_pid.derivative
        s.y_prev, s.u_hold, s.counter = c_pid.y_prev, c_pid.u_hold, c_pid.counter
    if reason == _native.ABANDONED:
        return io.running, io.done
    if reason != _native.OK:
        raise link.failure(_REASONS[reason], res.time, step=res.step, status=res.status)
    return None


def _integrand(name: str) -> Callable[[float, float], float]:
    """f(e, tau) of the integral KPI ``name`` (kpi.integral_kpi's integrands)."""
    return {
        "iae": lambda e, tau: abs(e),
        "itae": lambda e, tau: tau * abs(e),
        "ise": lambda e, tau: e * e,
        "itse": lambda e, tau: tau * e * e,
    }[name]


class _RunningKpi:
    """The running KPI of the early abandonment (as in loop.c): trapezoids of f(e, tau = k h)
    summed as the samples come in."""

    def __init__(self, stop: tuple[str, float], r: list[float], y0: float, h: float):
        self.g, self.limit, self.r, self.h = _integrand(stop[0]), stop[1], r, h
        self.g_prev = self.g(r[0] - y0, 0.0)
        self.running = 0.0

    def exceeds(self, k: int, yk: float) -> bool:
        """Add the trapezoid up to sample k (y[k] = yk); whether the sum is above the limit."""
        g_next = self.g(self.r[k] - yk, k * self.h)
        self.running += 0.5 * self.h * (self.g_prev + g_next)
        self.g_prev = g_next
        return self.running > self.limit


def _control(
    controller: Controller | None,
    a: _Arrays,
    u: list[float],
    r: list[float],
    outputs: Callable[[], dict[str, float]] | None = None,
) -> Callable[..., float]:
    """control(k, t, yk, last=False) -> u[k]: the controller's output at step k (kept in u),
    or without a controller the u given. A controller's output that is not finite raises,
    except the last one (computed after the run, never applied). A controller with
    ``watch_outputs`` (a live one, which shows them) is given ``outputs()``, the recorded
    outputs of the step, before each step."""
    if controller is None:
        return lambda k, t, yk, last=False: u[k]
    step, names = controller.step, a.z_names
    z = [row.tolist() for row in a.z]
    with_z = bool(names) and not isinstance(controller, PidController)
    watch = getattr(controller, "watch_outputs", None) if outputs is not None else None

    def control(k: int, t: float, yk: float, last: bool = False) -> float:
        if watch is not None:
            watch(outputs())
        zk = {name: z[j][k] for j, name in enumerate(names)} if with_z else {}
        uk = u[k] = step(t, r[k], yk, zk)
        if not (last or math.isfinite(uk)):
            raise SimulationError(f"the controller returned u = {uk} at t = {t:g} s (step {k})")
        return uk

    return control


def _held_inputs(a: _Arrays) -> list[list[float]]:
    """Per step, the inputs after u as the input buffer takes them: r (if the FMU has a setpoint
    input), then the disturbances."""
    rows = [a.r.tolist()] if a.with_r else []
    rows += [row.tolist() for row in a.z]
    return [list(col) for col in zip(*rows, strict=True)] if rows else [[]] * (a.n + 1)


def _run_python(
    link: RunLink,
    a: _Arrays,
    controller: Controller | None,
    t0: float,
    h: float,
    stop: tuple[str, float] | None = None,
) -> tuple[float, int] | None:
    # Locals and the link's raw calls: the per-step cost here is what the Python loop adds.
    vin, vout, write, read, do_step = link.steps()
    n, scale, n_in, n_out = a.n, a.scale, a.n_in, a.n_out
    r = a.r.tolist()
    held = _held_inputs(a)
    u = a.u_now = a.u.tolist()  # the failure message reads u of its step from it
    control = _control(
        controller, a, u, r, outputs=lambda: dict(zip(a.record, vout[1:n_out], strict=True))
    )
    y = [math.nan] * (n + 1)  # an abandoned run leaves its later samples unknown
    isfinite = math.isfinite

    def fail_y(k: int) -> SimulationError:
        return link.failure("the output y is not a finite number (diverged?)", t0 + k * h, step=k)

    if read() > 1:
        raise link.failure("reading the outputs failed", t0, step=0)
    yk = y[0] = vout[0]
    recorded = [vout[1:n_out]]
    kpi = _RunningKpi(stop, r, yk, h) if stop else None
    for k in range(n):
        t = t0 + k * h
        if not isfinite(yk):
            raise fail_y(k)
        vin[0] = control(k, t, yk) * scale
        vin[1:n_in] = held[k]
        if write() > 1:
            raise link.failure("setting the inputs failed", t, step=k)
        status = do_step(t, h)
        if status > 1:
            raise link.failure("doStep returned {status}", t, step=k, status=status)
        if read() > 1:
            raise link.failure("reading the outputs failed", t + h, step=k + 1)
        yk = y[k + 1] = vout[0]
        recorded.append(vout[1:n_out])
        if kpi is not None and kpi.exceeds(k + 1, yk):
            _store(a, y, u)
            return kpi.running, k + 2
    if not isfinite(yk):
        raise fail_y(n)
    control(n, t0 + n * h, yk, last=True)
    _store(a, y, u, recorded)
    return None


def _store(a: _Arrays, y: list[float], u: list[float], recorded: list | None = None) -> None:
    """The series of the Python loop into the run's arrays (the recorded outputs: one row of
    values per sample; left out of an abandoned run)."""
    a.y[:] = y
    a.u[:] = u
    for j in range(len(a.record) if recorded is not None else 0):
        a.extra[j] = [row[j] for row in recorded]


def _run(
    link: RunLink,
    a: _Arrays,
    controller: Controller | None,
    t0: float,
    h: float,
    native: bool | None,
    stop: tuple[str, float] | None = None,
) -> tuple[float, int] | None:
    """Run the loop, compiled where it can; (running KPI, steps done) when ``stop`` abandoned
    it, else None."""
    binding = _native_binding(link, controller, native)
    if binding is not None:
        stopped = _run_native(binding, link, a, controller, t0, h, stop)
    else:
        stopped = _run_python(link, a, controller, t0, h, stop)
    link.finish(t0 + (a.n if stopped is None else stopped[1] - 1) * h)
    return stopped


# --------------------------------------------------------------------------- public


def run_open_loop(
    port: LoopPort,
    *,
    u: float | np.ndarray,
    t0: float,
    n_steps: int,
    h: float,
    inputs: Mapping[str, float] | None = None,
    r: float = 0.0,
    record: Iterable[str] = (),
    native: bool | None = None,
) -> Trajectory:
    """Initialise the system at t0 and run n_steps steps of h (s) with the output u (%,
    a number or an array of shape (n+1,)) and constant ``inputs``; r goes to the FMU's setpoint
    input if it has one. Returns the trajectory (u as applied)."""
    a = _Arrays(port, n_steps, np.full(n_steps + 1, float(r)), {}, record)
    a.u[:] = u
    link = port.begin(
        t0=t0, t_end=t0 + n_steps * h, inputs=dict(inputs or {}), z_names=(), record=a.record,
        inputs_at=a.step_inputs, u=float(a.u[0]), r=float(r),
    )  # fmt: skip
    _run(link, a, None, t0, h, native)
    t = t0 + h * np.arange(n_steps + 1)
    return Trajectory(t=t, y=a.y, r=a.r, u=a.u, outputs=dict(zip(a.record, a.extra, strict=True)))


def find_steady_state(
    port: LoopPort,
    *,
    y_target: float,
    u_min: float,
    u_max: float,
    action: str,
    inputs: Mapping[str, float] | None = None,
    t_end: float,
    h: float,
    t0: float = 0.0,
    r: float | None = None,
    xtol: float | None = None,
    native: bool | None = None,
) -> SteadyState:
    """The constant u in [u_min, u_max] (%) whose open-loop run from t0 to t_end (s) ends at
    y(t_end) = y_target; Brent's method on u since y(t_end) is monotone in u.

    action: "direct" (y rises with u), "reverse" or "auto"; used to check the system's sense
    (a mismatch gives a warning; "auto" takes the sense found, see ``SteadyState.sense``). inputs: the constant FMU inputs of the initialisation (the
    disturbances at their initial values). r: the setpoint sent to the FMU's setpoint input, if
    any (default y_target). If y_target cannot be reached, u is the nearer limit and
    reachable=False. Leaves the FMU at t_end and saves that point in ``state``.
    """
    if not u_max > u_min:
        raise ValueError(f"u_max ({u_max}) must be above u_min ({u_min})")
    n = _steps(t0, t_end, h)
    late = max(0, min(n, round(0.9 * n)))
    search = _Search(
        port, y_target=y_target, t0=t0, n=n, h=h, inputs=dict(inputs or {}), native=native,
        r0=y_target if r is None else r,
    )  # fmt: skip
    f_lo, f_hi = search.f(u_min), search.f(u_max)
    notes = _sense_notes(f_lo, f_hi, u_min=u_min, u_max=u_max, span=t_end - t0, action=action)
    u_ss, reachable, note = _bracketed_root(
        search.f, f_lo, f_hi, u_min=u_min, u_max=u_max, y_target=y_target, xtol=xtol
    )
    notes += [note] if note else []
    traj, nfev = search.end_at(u_ss)
    state = port.save(replay=lambda: search.run(u_ss))
    for note in notes:
        port.note(note)
    return SteadyState(
        u=u_ss,
        y=float(traj.y[-1]),
        reachable=reachable,
        state=state,
        t=t0 + n * h,
        y_target=float(y_target),
        drift=float(traj.y[-1] - traj.y[late]),
        swing=float(np.ptp(traj.y[late:])),
        nfev=nfev,
        warnings=notes,
        y_span=(min(f_lo, f_hi) + y_target, max(f_lo, f_hi) + y_target),
        sense=(f_hi > f_lo) - (f_hi < f_lo),
        at_limits=(
            (f_lo + y_target, search.drifts[u_min]),
            (f_hi + y_target, search.drifts[u_max]),
        ),
    )


class _Search:
    """The open-loop runs of the steady-state search, u held from t0 for n steps of h: each u
    run once (Brent's method evaluates the bracket ends again), the last run kept (the FMU is
    at its end)."""

    def __init__(self, port: LoopPort, *, y_target, t0, n, h, inputs, r0, native):
        self.port, self.y_target, self.t0, self.n, self.h = port, y_target, t0, n, h
        self.inputs, self.r0, self.native = inputs, r0, native
        self.ends: dict[float, float] = {}  # u -> y(t_end)
        self.drifts: dict[float, float] = {}  # u -> y(t_end) - y at 90 % of the run
        self.last: tuple[float, Trajectory] | None = None  # the run the FMU is at now

    def run(self, u: float) -> Trajectory:
        try:
            traj = run_open_loop(
                self.port, u=u, t0=self.t0, n_steps=self.n, h=self.h, inputs=self.inputs,
                r=self.r0, native=self.native,
            )  # fmt: skip
        except SimulationError as exc:
            raise SimulationError(
                f"{exc.message} (in the search for the steady state at the initial setpoint "
                f"{self.y_target:g}: u held at {u:g} % from t = {self.t0:g} s)",
                code=exc.code,
            ) from exc
        self.last = (u, traj)
        return traj

    def f(self, u: float) -> float:
        """y(t_end) - y_target with u held."""
        if u not in self.ends:
            y = self.run(u).y
            self.ends[u] = float(y[-1])
            self.drifts[u] = float(y[-1] - y[max(0, min(self.n, round(0.9 * self.n)))])
        return self.ends[u] - self.y_target

    def end_at(self, u: float) -> tuple[Trajectory, int]:
        """The run of u, with the FMU at its end, and the runs spent in all."""
        nfev = len(self.ends)
        if self.last is not None and self.last[0] == u:
            return self.last[1], nfev  # the FMU is at the end of that run already
        return self.run(u), nfev + 1


def _sense_notes(
    f_lo: float, f_hi: float, *, u_min: float, u_max: float, span: float, action: str
) -> list[str]:
    """What the runs at u_min and u_max say against the stated action (sentences)."""
    rising = f_hi > f_lo
    if f_hi == f_lo:
        return [f"y does not respond to u between {u_min:g} and {u_max:g} % within {span:g} s"]
    if action != "auto" and rising != (action == "direct"):
        return [
            f"the system responds to u in the {'direct' if rising else 'reverse'} sense (y "
            f"{'rises' if rising else 'falls'} with u) but the controller is {action}-acting; "
            "check the action (e.g. a reverse-acting actuator) or the mapping"
        ]
    return []


def _bracketed_root(
    f: Callable[[float], float],
    f_lo: float,
    f_hi: float,
    *,
    u_min: float,
    u_max: float,
    y_target: float,
    xtol: float | None,
) -> tuple[float, bool, str | None]:
    """(u, reachable, a note or None): the root of f in [u_min, u_max] given f at both ends,
    or the nearer end when f does not change sign there."""
    if f_lo == 0.0:
        return u_min, True, None
    if f_hi == 0.0:
        return u_max, True, None
    if (f_lo < 0) == (f_hi < 0):
        u_ss = u_min if abs(f_lo) < abs(f_hi) else u_max
        y_lo, y_hi = f_lo + y_target, f_hi + y_target
        return (
            u_ss,
            False,
            (
                f"the initial setpoint {y_target:g} is out of reach: y(t_end) spans "
                f"{min(y_lo, y_hi):g}..{max(y_lo, y_hi):g} for u in {u_min:g}..{u_max:g} %; "
                f"starting from u = {u_ss:g} %"
            ),
        )
    tol = xtol if xtol is not None else 1e-7 * (u_max - u_min)
    return brentq(f, u_min, u_max, xtol=tol, rtol=4 * np.finfo(float).eps), True, None


def hold_output(
    port: LoopPort,
    *,
    u: float,
    y_target: float,
    inputs: Mapping[str, float] | None = None,
    t_end: float,
    h: float,
    t0: float = 0.0,
    r: float | None = None,
    native: bool | None = None,
) -> SteadyState:
    """The start state for a steady output u (%) already known (from find_steady_state on the
    same scenario): one open-loop run from t0 to t_end, saved. ``y_span`` stays unknown."""
    n = _steps(t0, t_end, h)
    r0 = y_target if r is None else r
    inputs = dict(inputs or {})

    def run() -> Trajectory:
        return run_open_loop(port, u=u, t0=t0, n_steps=n, h=h, inputs=inputs, r=r0, native=native)

    traj = run()
    state = port.save(replay=run)
    late = max(0, min(n, round(0.9 * n)))
    return SteadyState(
        u=float(u),
        y=float(traj.y[-1]),
        reachable=True,
        state=state,
        t=t0 + n * h,
        y_target=float(y_target),
        drift=float(traj.y[-1] - traj.y[late]),
        swing=float(np.ptp(traj.y[late:])),
        nfev=1,
    )


def simulate(
    port: LoopPort,
    controller: Controller,
    *,
    t0: float,
    n_steps: int,
    h: float,
    r: np.ndarray,
    z: Mapping[str, np.ndarray] | None = None,
    inputs: Mapping[str, float] | None = None,
    start: SteadyState | None = None,
    record: Iterable[str] = (),
    u0: float = 0.0,
    r_before: float | None = None,
    native: bool | None = None,
    stop_above: tuple[str, float] | None = None,
) -> Trajectory:
    """Closed loop from t0 for n_steps steps of h (s).

    r: setpoint series (K), shape (n_steps+1,), at t0 + k*h; z: disturbance input name ->
    series of the same shape; inputs: FMU inputs held constant; start: the steady state to
    start from (its FMU point is restored, the controller starts bumpless at its u), or None to
    initialise the system at t0 with output u0 (%); record: further FMU variables to record.
    r_before: the setpoint the start state was settled at (default r[0]); the controller
    resets bumpless against it, so a step at t0 acts through P and D at once.
    native: None = the compiled loop where possible, False = always the Python loop.
    stop_above: (KPI name, limit): stop the run once that integral KPI of e = r - y over
    tau = t - t0 ("iae", "itae", "ise" or "itse", trapezoidal as ``kpi.integral_kpi``), summed
    as the samples come in, exceeds the limit: its integrand is never negative, so the final
    KPI exceeds it too. Such a run is returned with ``abandoned`` set.
    Raises SimulationError with the FMU's message when the FMU fails.
    """
    inputs = dict(inputs or {})
    a = _Arrays(port, n_steps, r, dict(z or {}), record)
    if start is not None and start.state is None:
        raise ValueError("the steady state holds no saved point")
    # Restored, the constant inputs are set again; initialised, the disturbances start too.
    z0 = {name: float(a.z[j, 0]) for j, name in enumerate(a.z_names)}
    link = port.begin(
        t0=t0, t_end=t0 + n_steps * h, inputs=inputs if start is not None else {**inputs, **z0},
        z_names=a.z_names, record=a.record, inputs_at=a.step_inputs, u=u0, r=float(a.r[0]),
        state=start.state if start is not None else None,
    )  # fmt: skip
    u_start = start.u if start is not None else u0
    y0 = link.output()
    # Bumpless against the setpoint the plant settled at: a setpoint step at t0 then moves the
    # output through the proportional (and derivative) term at once, as a real PID does.
    r_reset = float(a.r[0]) if r_before is None else float(r_before)
    controller.reset(r0=r_reset, y0=y0, u0=u_start)
    stopped = _run(link, a, controller, t0, h, native, stop_above)
    t = t0 + h * np.arange(n_steps + 1)
    return Trajectory(
        t=t,
        y=a.y,
        r=a.r,
        u=a.u,
        z={name: a.z[j].copy() for j, name in enumerate(a.z_names)},
        outputs=dict(zip(a.record, a.extra, strict=True)),
        abandoned=stopped,
    )
