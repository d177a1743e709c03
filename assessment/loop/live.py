"""Live sessions: the controller under test runs outside this process and answers every step.

A live session is the tested run of one scenario with an external controller (a hardware
controller behind a gateway, a vendor's software). The master loop is the usual one
(``pipeline.run_tested``); its controller is an :class:`ExternalController` that, at every
communication step k, publishes the observation (time, scenario, step, y, r, z) through a
:class:`Channel` and waits for the controller's output u for that very step. How the
observation reaches the controller (Redis lists, files, an in-memory queue) is the channel's
business; this module knows no server, broker or web framework.

Steps are numbered 0 .. n_steps - 1 where n_steps = window / h + 1: the master loop computes
u[k] from y[k] for every sample of the window, the last one included (see ``cosim``).

Per exchange:

1. pacing: with ``pacing = f`` the observation of time t is published no earlier than
   wall0 + (t - t_first) / f, wall0 being the wall-clock time of the first published step
   (simulated time runs f times wall-clock time); with ``pacing = None`` at once;
2. ``channel.publish(observation, completed)``: the observation becomes the current one;
   ``completed`` are the exchanges finished since the last publish (their rows, u included);
3. ``channel.receive(k, timeout)``: the controller's answer to step k, or a timeout, a stop
   (the controller ends the session) or a cancel (the user stops the assessment). The channel
   makes a timeout final: an answer that comes later is refused, never applied.

A silent controller raises :class:`LiveError` (code ``live_timeout``, or ``live_no_controller``
when it never answered the first step of the attempt); the run fails with that reason and
everything already done stays. Resuming replays the outputs received so far (``replay``): the
FMU is deterministic, so the replayed steps give the same trajectory and the session continues
at the step where it stopped.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from assessment.config.loading import Config, load_config
from assessment.errors import LoopcheckError

# Session states, as the API reports them.
QUEUED = "queued"  # the simulation has not started (waiting for a worker, preparing)
WAITING = "waiting"  # the observation of the first step of this attempt awaits the controller
RUNNING = "running"  # the controller has answered at least one step of this attempt
DONE = "done"
TIMED_OUT = "timed_out"
FAILED = "failed"
CANCELLED = "cancelled"
STATES = (QUEUED, WAITING, RUNNING, DONE, TIMED_OUT, FAILED, CANCELLED)
ACTIVE = (QUEUED, WAITING, RUNNING)
ENDED = (DONE, TIMED_OUT, FAILED, CANCELLED)

# Error codes of a live session that did not end well (stable: the API and the UI key on them).
TIMEOUT = "live_timeout"
NO_CONTROLLER = "live_no_controller"
STOPPED = "live_stopped"
CANCELLED_CODE = "live_cancelled"
BAD_OUTPUT = "live_bad_output"
CHANNEL_LOST = "live_channel_lost"

#: The controller types whose tested run is a live session: over HTTP, or over BACnet.
LIVE_TYPES = ("external", "bacnet")


class LiveError(LoopcheckError):
    """A live session that cannot go on: the controller went silent, ended the session, sent an
    output the loop cannot apply, or the channel broke."""

    code = "live_error"


@dataclass(frozen=True)
class SessionInfo:
    """What a controller needs to know about a session before the first step.

    scenario: the scenario index; n_steps: exchanges (steps 0 .. n_steps - 1); h: the
    communication step (s); t0: the time of step 0 (s); u_min/u_max: the output limits (%);
    action: "direct" or "reverse"; step_timeout/connect_timeout: seconds the loop waits for an
    answer (connect_timeout for the first step of an attempt); pacing: None or the factor of
    simulated over wall-clock time; start: the bumpless start point {"r": setpoint the plant
    settled at (K), "y": y at step 0 (K), "u": the output held until then (%)}; z: the names
    of the disturbances in each observation; first_step: the step this attempt starts at (> 0
    when resumed).
    """

    scenario: int
    n_steps: int
    h: float
    t0: float
    u_min: float
    u_max: float
    action: str
    step_timeout: float
    connect_timeout: float
    pacing: float | None
    start: Mapping[str, float]
    z: tuple[str, ...] = ()
    first_step: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "n_steps": self.n_steps,
            "h": self.h,
            "t0": self.t0,
            "u_min": self.u_min,
            "u_max": self.u_max,
            "action": self.action,
            "step_timeout": self.step_timeout,
            "connect_timeout": self.connect_timeout,
            "pacing": self.pacing,
            "start": dict(self.start),
            "z": list(self.z),
            "first_step": self.first_step,
        }


@dataclass(frozen=True)
class Observation:
    """The loop at step ``step``: time t (s), measurement y, setpoint r, disturbances z
    (name -> value) and u_prev, the output applied over the previous step (%; the start
    output at step 0)."""

    step: int
    t: float
    y: float
    r: float
    z: Mapping[str, float]
    u_prev: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "t": self.t,
            "y": self.y,
            "r": self.r,
            "z": dict(self.z),
            "u_prev": self.u_prev,
        }


@dataclass(frozen=True)
class Row:
    """One finished exchange: the observation of step ``step`` and the u answered to it."""

    step: int
    t: float
    y: float
    r: float
    z: Mapping[str, float]
    u: float

    def to_list(self) -> list:
        """Compact form [step, t, y, r, u, {z}] for channels and storage."""
        return [self.step, self.t, self.y, self.r, self.u, dict(self.z)]

    @classmethod
    def from_list(cls, row: Sequence) -> Row:
        return cls(
            step=int(row[0]),
            t=float(row[1]),
            y=float(row[2]),
            r=float(row[3]),
            u=float(row[4]),
            z=dict(row[5]) if len(row) > 5 and row[5] else {},
        )


@dataclass(frozen=True)
class Answer:
    """What the channel got for a step: kind "u" (with ``u`` in %), "timeout" (nothing came in
    time, and nothing will be accepted for that step any more), "stop" (the controller ended
    the session) or "cancel" (the assessment was stopped); ``message`` says why, if known."""

    kind: str
    u: float = math.nan
    message: str = ""


class Channel(Protocol):
    """The way observations go out to the controller and its outputs come back."""

    def begin(self, info: SessionInfo) -> None:
        """The attempt starts: the session's facts are known and its trajectory is empty."""
        ...

    def publish(self, observation: Observation, completed: Sequence[Row]) -> None:
        """Make ``observation`` the current one (answering the controller's pending call) and
        append the exchanges ``completed`` since the last publish to the trajectory."""
        ...

    def receive(self, step: int, timeout: float) -> Answer:
        """The controller's answer to ``step``, waiting at most ``timeout`` seconds."""
        ...

    def end(self, outcome: LiveOutcome, completed: Sequence[Row]) -> None:
        """The attempt is over: record the outcome (answering a pending call with it)."""
        ...


@dataclass
class LiveOutcome:
    """How an attempt of a live session ended.

    state: one of ENDED; step: the exchanges finished (rows); error: {"code", "message"} or
    None; tested: the ``pipeline.run_tested`` part (status "ok" with KPIs and trajectory, or
    "failed" with the reason); rows: every finished exchange, replayed ones included.
    """

    state: str
    step: int
    error: dict | None
    tested: dict
    rows: list[Row] = field(default_factory=list)

    @property
    def outputs(self) -> list[float]:
        """The outputs u (%) received so far, in step order: what a resume replays."""
        return [row.u for row in self.rows]

    def to_dict(self) -> dict[str, Any]:
        return {"state": self.state, "step": self.step, "error": self.error}


class ExternalController:
    """The controller under test as seen by the master loop: each ``step`` asks the external
    controller over ``channel`` (see the module docstring).

    scenario: scenario index; n_steps: exchanges of the run; h: communication step (s);
    u_min/u_max: limits (%) an answer must lie within; action: the loop's sense, passed on;
    step_timeout: s to wait per step; connect_timeout: s to wait for the first step of this
    attempt (default step_timeout); pacing: None (as fast as answered) or the factor of
    simulated over wall-clock time; replay: outputs (%) of steps 0.. already received in an
    earlier attempt, applied without asking; clock/sleep: monotonic seconds and a sleep, for
    tests.
    """

    def __init__(
        self,
        channel: Channel,
        *,
        scenario: int,
        n_steps: int,
        h: float,
        u_min: float = 0.0,
        u_max: float = 100.0,
        action: str = "direct",
        step_timeout: float = 30.0,
        connect_timeout: float | None = None,
        pacing: float | None = None,
        replay: Sequence[float] = (),
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ):
        if not step_timeout > 0:
            raise ValueError(f"step_timeout must be > 0, got {step_timeout}")
        if pacing is not None and not pacing > 0:
            raise ValueError(f"pacing must be None or > 0, got {pacing}")
        if len(replay) > n_steps:
            raise ValueError(f"{len(replay)} outputs to replay but the run has {n_steps} steps")
        self.channel = channel
        self.scenario, self.n_steps, self.h = int(scenario), int(n_steps), float(h)
        self.u_min, self.u_max, self.action = float(u_min), float(u_max), action
        self.step_timeout = float(step_timeout)
        self.connect_timeout = float(connect_timeout or step_timeout)
        self.pacing = pacing
        self.replay = [float(u) for u in replay]
        self._clock, self._sleep = clock, sleep
        self.rows: list[Row] = []
        self._pending: list[Row] = []
        self._k = 0
        self._u_prev = math.nan
        self._wall0: float | None = None
        self._t_first = 0.0
        self._begun = False
        self.info: SessionInfo | None = None

    @property
    def first_step(self) -> int:
        """The step this attempt asks the controller first (after the replayed ones)."""
        return len(self.replay)

    def reset(self, *, r0: float, y0: float, u0: float) -> None:
        """The run starts at setpoint r0, measurement y0 and output u0 (%): tell the channel."""
        self.rows, self._pending, self._k = [], [], 0
        self._u_prev = float(u0)
        self._wall0 = None
        self.info = SessionInfo(
            scenario=self.scenario,
            n_steps=self.n_steps,
            h=self.h,
            t0=math.nan,
            u_min=self.u_min,
            u_max=self.u_max,
            action=self.action,
            step_timeout=self.step_timeout,
            connect_timeout=self.connect_timeout,
            pacing=self.pacing,
            start={"r": float(r0), "y": float(y0), "u": float(u0)},
            first_step=self.first_step,
        )
        self._begun = False

    def _begin(self, t: float, z: Mapping[str, float]) -> None:
        # t0 and the disturbance names are known at the first step only.
        assert self.info is not None
        info = self.info
        self.info = SessionInfo(**{**info.__dict__, "t0": t, "z": tuple(z)})
        self.channel.begin(self.info)
        self._begun = True

    def step(self, t: float, r: float, y: float, z: Mapping[str, float]) -> float:
        """The external controller's u (%) for step k at time t (s)."""
        if self.info is None:
            raise RuntimeError("reset the controller before the first step")
        k = self._k
        self._k = k + 1
        if not self._begun:
            self._begin(t - k * self.h, z)
        if k < len(self.replay):
            u = self.replay[k]
        else:
            observation = Observation(step=k, t=t, y=y, r=r, z=dict(z), u_prev=self._u_prev)
            self._pace(k, t)
            self.channel.publish(observation, self._pending)
            self._pending = []
            u = self._ask(k, t)
        row = Row(step=k, t=t, y=y, r=r, z=dict(z), u=u)
        self.rows.append(row)
        self._pending.append(row)
        self._u_prev = u
        return u

    def _pace(self, k: int, t: float) -> None:
        if self.pacing is None:
            return
        now = self._clock()
        if self._wall0 is None:
            self._wall0, self._t_first = now, t
            return
        wait = self._wall0 + (t - self._t_first) / self.pacing - now
        if wait > 0:
            self._sleep(wait)

    def _ask(self, k: int, t: float) -> float:
        first = k == self.first_step
        timeout = self.connect_timeout if first else self.step_timeout
        answer = self.channel.receive(k, timeout)
        if answer.kind == "u":
            u = answer.u
            if not (math.isfinite(u) and self.u_min <= u <= self.u_max):
                raise LiveError(
                    f"the controller's output u = {u!r} for step {k} is not a number within "
                    f"{self.u_min:g}..{self.u_max:g} %",
                    code=BAD_OUTPUT,
                )
            return float(u)
        where = f"step {k} (t = {t:g} s)"
        if answer.kind == "timeout":
            if first:
                raise LiveError(
                    answer.message
                    or f"no controller answered {where} within {timeout:g} s "
                    f"(connect_timeout): the session was never taken up",
                    code=NO_CONTROLLER,
                )
            raise LiveError(
                answer.message
                or f"the controller went silent: no output for {where} within {timeout:g} s "
                "(step_timeout)",
                code=TIMEOUT,
            )
        if answer.kind == "stop":
            raise LiveError(
                f"the controller ended the session at {where}"
                + (f": {answer.message}" if answer.message else ""),
                code=STOPPED,
            )
        if answer.kind == "cancel":
            raise LiveError(f"the assessment was cancelled at {where}", code=CANCELLED_CODE)
        raise LiveError(
            answer.message or f"the channel broke while waiting for {where}", code=CHANNEL_LOST
        )

    def watch_outputs(self, values: Mapping[str, float]) -> None:
        """The further outputs of the coming step, for a channel that shows them."""
        show = getattr(self.channel, "outputs", None)
        if show is not None:
            show(values)

    def pending_rows(self) -> list[Row]:
        """Exchanges finished since the last publish (the last step's row at the end)."""
        return list(self._pending)


_STATE_OF_CODE = {
    TIMEOUT: TIMED_OUT,
    NO_CONTROLLER: TIMED_OUT,
    CANCELLED_CODE: CANCELLED,
}


def controller_for(
    cfg: Config,
    scenario: Mapping[str, Any],
    channel: Channel,
    *,
    replay: Sequence[float] = (),
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> ExternalController:
    """The ExternalController of one scenario of an assessment whose controller is external
    (over HTTP) or a BACnet controller (whose channel paces the loop itself)."""
    if cfg.controller_type not in LIVE_TYPES:
        raise ValueError(f"the controller under test is {cfg.controller_type}, not external")
    c, sim = cfg.controller, cfg.simulation
    return ExternalController(
        channel,
        scenario=int(scenario["index"]),
        n_steps=sim.n_steps - sim.n_init + 1,
        h=sim.step,
        u_min=float(c.get("u_min", 0.0)),
        u_max=float(c.get("u_max", 100.0)),
        action=c.get("action", "direct"),
        step_timeout=float(c.get("step_timeout", 30.0)),
        connect_timeout=c.get("connect_timeout"),
        pacing=c.get("pacing") if cfg.controller_type == "external" else None,
        replay=replay,
        clock=clock,
        sleep=sleep,
    )


def run_live(
    config: Mapping[str, Any] | Config,
    scenario: Mapping[str, Any],
    channel: Channel,
    *,
    replay: Sequence[float] = (),
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> LiveOutcome:
    """The tested run of one scenario with the external controller on ``channel``.

    ``config`` is the complete config of ``pipeline.plan``; ``replay`` the outputs of an
    earlier attempt to apply before asking again. Never raises for what the controller does:
    the outcome says how the attempt ended, and ``channel.end`` has been told.
    """
    from assessment import pipeline  # the loop's modules load where a session runs

    cfg = config if isinstance(config, Config) else load_config(config, check_model=False)
    controller = controller_for(cfg, scenario, channel, replay=replay, clock=clock, sleep=sleep)
    tested = pipeline.run_tested(cfg, scenario, controller=controller)
    error = tested.get("error")
    if tested["status"] == "ok":
        state = DONE
    else:
        state = _STATE_OF_CODE.get((error or {}).get("code"), FAILED)
    outcome = LiveOutcome(
        state=state,
        step=len(controller.rows),
        error=error,
        tested=tested,
        rows=list(controller.rows),
    )
    channel.end(outcome, controller.pending_rows())
    return outcome


class QueueChannel:
    """A channel within one process (threads): the loop on one side, a controller calling
    :meth:`observe` and :meth:`answer` on the other. For tests and embedding in Python."""

    def __init__(self):
        self._answers: queue.Queue[Answer] = queue.Queue()
        self._changed = threading.Condition()
        self.info: SessionInfo | None = None
        self.observation: Observation | None = None
        self.rows: list[Row] = []
        self.outcome: LiveOutcome | None = None
        self.published: list[tuple[float, int]] = []  # (clock time, step) of each publish

    # the loop's side
    def begin(self, info: SessionInfo) -> None:
        with self._changed:
            self.info, self.rows = info, []
            self._changed.notify_all()

    def publish(self, observation: Observation, completed: Sequence[Row]) -> None:
        with self._changed:
            self.rows.extend(completed)
            self.observation = observation
            self.published.append((time.monotonic(), observation.step))
            self._changed.notify_all()

    def receive(self, step: int, timeout: float) -> Answer:
        try:
            return self._answers.get(timeout=timeout)
        except queue.Empty:
            return Answer("timeout")

    def end(self, outcome: LiveOutcome, completed: Sequence[Row]) -> None:
        with self._changed:
            self.rows.extend(completed)
            self.outcome = outcome
            self.observation = None
            self._changed.notify_all()

    # the controller's side
    def observe(self, after: int = -1, timeout: float = 10.0) -> Observation | None:
        """The first observation with step > ``after``; None once the session has ended."""
        with self._changed:
            ok = self._changed.wait_for(
                lambda: (
                    self.outcome is not None
                    or (self.observation is not None and self.observation.step > after)
                ),
                timeout=timeout,
            )
            if not ok:
                raise TimeoutError(f"no observation after step {after} within {timeout} s")
            return None if self.outcome is not None else self.observation

    def answer(self, u: float) -> None:
        self._answers.put(Answer("u", u=float(u)))

    def stop(self, message: str = "") -> None:
        self._answers.put(Answer("stop", message=message))
