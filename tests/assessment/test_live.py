"""The engine side of live sessions (assessment.loop.live) on an in-process channel: no server.

The external controller here is the engine's own PidController on the other side of a
QueueChannel, so the run must equal the built-in PID run (the compiled loop) exactly.
"""

from __future__ import annotations

import threading

import pytest

from assessment import pipeline
from assessment.loop import live
from assessment.loop.controllers import PidController
from tests.assessment.configs import fopdt_config

KP, TI = 1.0, 100.0


@pytest.fixture(scope="module")
def planned():
    config = fopdt_config(2)
    config["controller"] = {"type": "external", "step_timeout": 5.0}
    plan = pipeline.plan(config)
    builtin = dict(plan["config"], controller={"type": "pid", "kp": KP, "ti": TI})
    return plan, builtin


def pid_client(channel: live.QueueChannel, *, answers: int | None = None, stop=False):
    """Answer the loop with a PID until it ends, or ``answers`` steps (then stop or go silent)."""

    def run():
        obs = channel.observe()
        info = channel.info
        pid = PidController(KP, TI, h=info.h, u_min=info.u_min, u_max=info.u_max)
        pid.reset(r0=info.start["r"], y0=info.start["y"], u0=info.start["u"])
        for row in channel.rows:  # a resumed session: rebuild the state from the steps so far
            pid.step(row.t, row.r, row.y, row.z)
        n = 0
        while obs is not None:
            if answers is not None and n == answers:
                if stop:
                    channel.stop("maintenance")
                return
            channel.answer(pid.step(obs.t, obs.r, obs.y, obs.z))
            n += 1
            obs = channel.observe(obs.step)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_a_pid_behind_the_channel_equals_the_builtin_pid(planned):
    plan, builtin = planned
    scenario = plan["scenarios"][0]
    channel = live.QueueChannel()
    pid_client(channel)
    outcome = live.run_live(plan["config"], scenario, channel)
    assert outcome.state == "done" and outcome.error is None
    expected = pipeline.run_tested(builtin, scenario)["tested"]
    got = outcome.tested["tested"]
    assert got["kpis"] == expected["kpis"]
    assert got["trajectory"]["u"] == expected["trajectory"]["u"]
    # Every exchange reached the channel once, in order, and the session's facts are right.
    n = len(expected["trajectory"]["t"])
    assert [r.step for r in channel.rows] == list(range(n)) and outcome.step == n
    assert channel.info.n_steps == n and channel.info.t0 == expected["trajectory"]["t"][0]
    assert channel.info.z == ("d",)


def test_a_silent_controller_times_out_at_the_step_it_left(planned):
    plan, _ = planned
    config = dict(plan["config"], controller={**plan["config"]["controller"], "step_timeout": 0.2})
    channel = live.QueueChannel()
    pid_client(channel, answers=5)
    outcome = live.run_live(config, plan["scenarios"][0], channel)
    assert outcome.state == "timed_out" and outcome.step == 5
    assert outcome.error["code"] == live.TIMEOUT
    assert "step 5 " in outcome.error["message"] and "0.2 s" in outcome.error["message"]
    assert channel.outcome is outcome and len(outcome.outputs) == 5


def test_no_controller_at_all_is_told_apart_from_one_that_went_silent(planned):
    plan, _ = planned
    controller = {**plan["config"]["controller"], "connect_timeout": 0.1}
    outcome = live.run_live(
        dict(plan["config"], controller=controller), plan["scenarios"][0], live.QueueChannel()
    )
    assert (outcome.state, outcome.step, outcome.error["code"]) == (
        "timed_out",
        0,
        live.NO_CONTROLLER,
    )


def test_a_controller_that_stops_ends_the_session_failed_with_its_reason(planned):
    plan, _ = planned
    channel = live.QueueChannel()
    pid_client(channel, answers=3, stop=True)
    outcome = live.run_live(plan["config"], plan["scenarios"][0], channel)
    assert outcome.state == "failed" and outcome.error["code"] == live.STOPPED
    assert "maintenance" in outcome.error["message"] and outcome.step == 3


def test_a_resume_replays_the_outputs_and_continues_as_if_never_interrupted(planned):
    plan, builtin = planned
    scenario = plan["scenarios"][1]
    config = dict(plan["config"], controller={**plan["config"]["controller"], "step_timeout": 0.2})
    first = live.QueueChannel()
    pid_client(first, answers=40)
    interrupted = live.run_live(config, scenario, first)
    assert interrupted.state == "timed_out" and interrupted.step == 40

    second = live.QueueChannel()
    second.rows = []
    observed: list[int] = []

    def client():
        obs = second.observe()
        observed.append(obs.step)
        info = second.info
        pid = PidController(KP, TI, h=info.h, u_min=info.u_min, u_max=info.u_max)
        pid.reset(r0=info.start["r"], y0=info.start["y"], u0=info.start["u"])
        for row in second.rows:
            pid.step(row.t, row.r, row.y, row.z)
        while obs is not None:
            second.answer(pid.step(obs.t, obs.r, obs.y, obs.z))
            obs = second.observe(obs.step)

    threading.Thread(target=client, daemon=True).start()
    resumed = live.run_live(config, scenario, second, replay=interrupted.outputs)
    assert resumed.state == "done"
    assert observed == [40] and second.info.first_step == 40
    expected = pipeline.run_tested(builtin, scenario)["tested"]
    assert resumed.tested["tested"]["kpis"] == expected["kpis"]


def test_an_output_outside_the_limits_is_never_applied(planned):
    plan, _ = planned
    channel = live.QueueChannel()
    channel.answer(150.0)
    outcome = live.run_live(plan["config"], plan["scenarios"][0], channel)
    assert outcome.state == "failed" and outcome.error["code"] == live.BAD_OUTPUT
    assert outcome.step == 0


class FakeClock:
    """Monotonic time that only the sleeps move."""

    def __init__(self):
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


class ScriptedChannel:
    """Answers every step with a constant u at once and notes the clock at each publish."""

    def __init__(self, clock: FakeClock, u: float = 30.0):
        self.clock, self.u = clock, u
        self.published: list[tuple[int, float]] = []

    def begin(self, info):
        self.info = info

    def publish(self, observation, completed):
        self.published.append((observation.step, self.clock()))

    def receive(self, step, timeout):
        self.clock.now += 0.001  # the controller takes 1 ms to answer
        return live.Answer("u", u=self.u)

    def end(self, outcome, completed):
        self.outcome = outcome


@pytest.mark.parametrize("factor", [1.0, 50.0])
def test_pacing_publishes_each_step_at_its_scaled_wall_clock_time(planned, factor):
    plan, _ = planned
    controller = {**plan["config"]["controller"], "pacing": factor}
    clock = FakeClock()
    channel = ScriptedChannel(clock)
    outcome = live.run_live(
        dict(plan["config"], controller=controller),
        plan["scenarios"][0],
        channel,
        clock=clock,
        sleep=clock.sleep,
    )
    assert outcome.state == "done"
    h = plan["config"]["simulation"]["step"]
    t_first = channel.published[0][1]
    for step, at in channel.published:
        assert at == pytest.approx(t_first + step * h / factor, abs=1e-9)
    # Without pacing nothing waits.
    clock2 = FakeClock()
    live.run_live(
        plan["config"],
        plan["scenarios"][0],
        ScriptedChannel(clock2),
        clock=clock2,
        sleep=clock2.sleep,
    )
    assert clock2.sleeps == []
