"""The paced loop of a DDC controller over BACnet: the tested run of a scenario on the device.

The master loop is the usual one (``pipeline.run_tested`` through ``live.run_live``): an
``ExternalController`` asks a channel for u at every communication step, here a
:class:`BacnetChannel` on a ``PlantDevice`` (``assessment.loop.bacnet_device``). The channel
owns the wall clock, since a DDC controller runs on its own schedule:

- ``begin``: the output relinquished to the start output u0, the setpoint the plant settled
  at, y0 and the clock at t0 - h are set, then the run object goes active, so a controller
  starts bumpless from what it reads (or is told by COV);
- step k, ``publish``: the disturbances and further outputs, the setpoint r[k], y[k], then the
  clock t[k] are set (in this order: a controller that acts on the clock's COV has the rest);
- the controller shows up with a first write (its start output, up to ``connect_timeout``)
  before step 0 goes out, so what it reads then is the start state;
- step k, ``receive``: u[k] is the output's present value at the end of step k, which is
  wall0 + (k + 1) h / pacing, wall0 being when the first step went out. With ``sampling: "write"`` a step also does not
  end before the controller has written after its values were published (up to
  ``step_timeout``): the loop then never races the controller, whatever the machine's load,
  and u[k] is what the controller computed from y[k]. With ``sampling: "hold"`` (the default)
  the output is simply held, as an actuator holds it, and the scenario ends when no write came
  for ``step_timeout`` seconds (checked every ``CHECK_S`` at the most while waiting).

A step whose values go out after its time (the simulation, or the controller in write mode,
slower than the pace) is late; the tested run's warnings say how many steps were late and by
how much at the most, and name a pause of the controller (a restart, a stall) that the loop
survived. A silent controller ends the scenario as a silent HTTP controller does
(``live.LiveError``, code ``live_timeout``, or ``live_no_controller`` when it never wrote).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from assessment.config.bacnet import BacnetConfig
from assessment.config.loading import Config, load_config
from assessment.loop import live
from assessment.loop.bacnet_device import PlantDevice, points

#: Longest single wait of the channel, so that it checks for silence and calls ``tick``.
CHECK_S = 0.5
#: A step is late when its values go out more than this share of a step after its time.
LATE_SHARE = 0.25
#: A wait for the controller's write longer than this many steps (and than PAUSE_MIN_S) is a
#: pause of the controller that the warnings name.
PAUSE_STEPS = 5.0
PAUSE_MIN_S = 0.5


def device_for(cfg: Config) -> PlantDevice:
    """The (unopened) device of an assessment whose controller is a BACnet controller: its
    objects for y, the further outputs and the disturbances, in the model's units."""
    bac = cfg.bacnet()
    disturbances = [d.variable for d in cfg.doe.disturbances]
    return PlantDevice(
        bac,
        points(
            bac,
            y=cfg.system.y,
            outputs=cfg.system.outputs,
            disturbances=disturbances,
            units=_units(cfg, [cfg.system.y, *cfg.system.outputs, *disturbances]),
        ),
    )


def _units(cfg: Config, names: Sequence[str]) -> dict[str, str | None]:
    """FMU variable -> unit, from the model description (none when it cannot be read)."""
    from assessment.fmi.fmu_description import describe_model  # reads the XML only

    try:
        info = describe_model(cfg.system.fmu_path or cfg.system.resolve_fmu())
    except Exception:  # noqa: BLE001 - units are a courtesy; the run reports a broken FMU
        return {}
    out = {}
    for name in names:
        v = info.variable(name)
        out[name] = v.unit if v is not None else None
    return out


class BacnetChannel:
    """``live.Channel`` on a BACnet device (see the module docstring).

    ``tick()`` is called at least every ``CHECK_S`` while the channel waits and after each
    step; an ``live.Answer`` it returns (a stop, a cancel from elsewhere) ends the wait with
    that answer. ``clock``/``sleep``: monotonic seconds and a sleep.
    """

    def __init__(
        self,
        device: PlantDevice,
        cfg: BacnetConfig,
        *,
        tick: Callable[[], live.Answer | None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ):
        self.device, self.cfg = device, cfg
        self._tick = tick or (lambda: None)
        self._clock, self._sleep = clock, sleep
        self.info: live.SessionInfo | None = None
        self._values: dict[str, float] = {}
        self._seen = 0  # writes before the current step's values went out
        self._t = math.nan
        self._wall0: float | None = None  # when the attempt's first step went out
        self._t_first = 0.0
        self._begun_at = 0.0
        self.late = 0  # steps whose values went out late
        self.max_lag = 0.0  # s, the largest lag of a step's values behind its time
        self.steps = 0
        self.pause: tuple[float, int, float] | None = None  # (s, step, t) of the longest wait

    def outputs(self, values: Mapping[str, float]) -> None:
        """The further outputs of the current step (the loop calls it before each step)."""
        self._values.update(values)

    def begin(self, info: live.SessionInfo) -> None:
        self.device.open()  # a device that cannot bind fails the run with the reason
        self.info = info
        start = info.start
        self.late, self.max_lag, self.steps, self.pause = 0, 0.0, 0, None
        self._begun_at = self._clock()
        self._seen = self.device.writes
        self._t = info.t0 + (info.first_step - 1) * info.h
        self.device.start_run(
            t=self._t,
            r=float(start["r"]),
            y=float(start["y"]),
            u=float(start["u"]),
            values=self._values,  # the further outputs; the disturbances come with step 0
        )
        # The controller shows up with a first write (its start output) before step 0 goes
        # out, so that it reads the start state, not the first step's values.
        answer = self._await_write(info.first_step, info.connect_timeout, "connect_timeout")
        if answer is not None:
            code = {"timeout": live.NO_CONTROLLER, "stop": live.STOPPED}
            raise live.LiveError(
                answer.message or "the session was stopped before its first step",
                code=code.get(
                    answer.kind,
                    live.CANCELLED_CODE if answer.kind == "cancel" else live.CHANNEL_LOST,
                ),
            )
        self._wall0 = self._clock()

    def publish(self, observation: live.Observation, completed: Sequence[live.Row]) -> None:
        if observation.step > self.info.first_step:
            lag = self._clock() - self._end_of(observation.step - 1)
            self.max_lag = max(self.max_lag, lag)
            if lag > LATE_SHARE * self.info.h / self.cfg.pacing:
                self.late += 1
        self._t = observation.t
        self._seen = self.device.publish(
            t=observation.t,
            r=observation.r,
            y=observation.y,
            values={**observation.z, **self._values},
        )
        self._published_at = self._clock()
        self.steps += 1

    def _end_of(self, step: int) -> float:
        """Wall-clock time at which ``step`` ends."""
        assert self.info is not None and self._wall0 is not None
        return self._wall0 + (step - self.info.first_step + 1) * self.info.h / self.cfg.pacing

    def receive(self, step: int, timeout: float) -> live.Answer:
        assert self.info is not None
        if self.cfg.sampling == "write":
            answer = self._await_write(step, self.cfg.step_timeout, "step_timeout")
            if answer is not None:
                return answer
        answer = self._hold_until(self._end_of(step), step)
        if answer is None:
            answer = self._tick()
        return answer or live.Answer("u", u=self.device.output())

    def _await_write(self, step: int, timeout: float, name: str) -> live.Answer | None:
        """Wait for a write after the step's values went out; a timeout or the tick's answer."""
        began = self._clock()
        end = began + timeout
        while not self.device.wait_write(self._seen, min(CHECK_S, end - self._clock())):
            answer = self._tick()
            if answer is not None:
                return answer
            if self._clock() >= end:
                return live.Answer(
                    "timeout",
                    message=(
                        f"the controller did not write {self._u_name()} after the values of step "
                        f"{step} (t = {self._t:g} s) went out, within {timeout:g} s ({name})"
                    ),
                )
        waited = self._clock() - began
        if self._wall0 is not None and waited > max(
            PAUSE_MIN_S, PAUSE_STEPS * self.info.h / self.cfg.pacing
        ):
            if self.pause is None or waited > self.pause[0]:
                self.pause = (waited, step, self._t)
        return None

    def _hold_until(self, deadline: float, step: int) -> live.Answer | None:
        """Sleep until ``deadline`` in parts; the scenario ends when the controller has not
        written for step_timeout seconds."""
        while True:
            now = self._clock()
            last = self.device.last_write
            silent = now - (last if last is not None else self._begun_at)
            if silent > self.cfg.step_timeout:
                return live.Answer(
                    "timeout",
                    message=(
                        f"the controller stopped writing {self._u_name()}: no write for "
                        f"{silent:.1f} s at step {step} (t = {self._t:g} s; step_timeout "
                        f"{self.cfg.step_timeout:g} s)"
                    ),
                )
            if now >= deadline:
                return None
            self._sleep(min(CHECK_S, deadline - now, self.cfg.step_timeout - silent + 1e-3))
            answer = self._tick()
            if answer is not None:
                return answer

    def _u_name(self) -> str:
        return f"analog-output {self.cfg.objects['u']}"

    def end(self, outcome: live.LiveOutcome, completed: Sequence[live.Row]) -> None:
        self.device.end_run()

    def warnings(self) -> list[str]:
        """What the tested run should say about its pace and the controller's pauses."""
        out = []
        if self.late:
            out.append(
                f"the BACnet loop fell behind its pace ({self.cfg.pacing:g}x) at {self.late} of "
                f"{self.steps} steps, by up to {self.max_lag * 1000:.0f} ms: the simulation"
                + (" or the controller's writes" if self.cfg.sampling == "write" else "")
                + " could not keep up; a lower pacing keeps the loop on time"
            )
        if self.pause is not None:
            waited, step, t = self.pause
            out.append(
                f"the controller did not write for {waited:.1f} s before step {step} "
                f"(t = {t:g} s) and then went on (a restart or a stall of the controller)"
            )
        return out


def run_bacnet(
    config: Mapping[str, Any] | Config,
    scenario: Mapping[str, Any],
    device: PlantDevice,
    *,
    replay: Sequence[float] = (),
    tick: Callable[[], live.Answer | None] | None = None,
    wrap: Callable[[BacnetChannel], live.Channel] | None = None,
) -> live.LiveOutcome:
    """The tested run of one scenario with the DDC controller on the open ``device``.

    ``wrap`` may put the channel inside another (the web app mirrors each step into its live
    session store); ``replay`` and the outcome as in ``live.run_live``. The tested run's
    warnings include the channel's (late steps, pauses of the controller).
    """
    cfg = config if isinstance(config, Config) else load_config(config, check_model=False)
    channel = BacnetChannel(device, cfg.bacnet(), tick=tick)
    outcome = live.run_live(cfg, scenario, wrap(channel) if wrap else channel, replay=replay)
    extra = channel.warnings()
    if extra:
        outcome.tested["warnings"] = list(outcome.tested.get("warnings") or []) + extra
    return outcome
