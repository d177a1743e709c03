"""A DDC controller over BACnet in the loop: the plant's device, the paced loop and a PI in a
process of its own (tests/bacnet_controller.py) on the loopback interface.

The assessment is the reheater's pump loop over 4 scenarios at pacing 25 with lock-step
sampling: the BACnet PI gives the built-in PID's ITAE per scenario, and the references, eta
and the suggestion follow as for any run. A controller that stops writing ends its scenario
with the reason; one that restarts mid-scenario is survived and named.
"""

from __future__ import annotations

import socket
import threading

import pytest

from assessment import pipeline
from assessment.config.loading import load_config
from assessment.errors import ConfigError
from assessment.loop import bacnet_loop, live
from assessment.loop.bacnet_device import BacnetError, engineering_units
from tests.assessment.configs import bacnet_config
from tests.bacnet_controller import free_udp_port, start_controller, stop

pytestmark = pytest.mark.slow

KP, TI = 1.2, 130.0  # the pump loop's tested PI (examples/reheater-pump-loop.json)


def builtin_itae(config: dict, scenario: dict) -> float:
    pid = {**config, "controller": {"type": "pid", "kp": KP, "ti": TI, "td": 0.0}}
    return pipeline.run_tested(pid, scenario)["tested"]["kpis"]["itae"]


@pytest.fixture(scope="module")
def assessed():
    """The 4-scenario assessment over BACnet: plan, per scenario the tested run on the device
    and the reference from simulation, then the summary."""
    port = free_udp_port()
    # Lock-step: each step waits for the controller's write, so the pace sets the wall time
    # (18 s against 43 s at pacing 10), not the run (the ITAE within 2.1e-7 of the built-in
    # PID's at 25).
    planned = pipeline.plan(bacnet_config(port, pacing=25))
    config = planned["config"]
    cfg = load_config(config, check_model=False)
    controller = None
    with bacnet_loop.device_for(cfg) as device:
        try:
            controller = start_controller(port, free_udp_port())
            outcomes, results = [], []
            for scenario in planned["scenarios"]:
                outcome = bacnet_loop.run_bacnet(cfg, scenario, device)
                outcomes.append(outcome)
                reference = pipeline.run_reference(cfg, scenario)
                results.append(pipeline.combine(cfg, outcome.tested, reference))
        finally:
            if controller is not None:
                stop(controller)
    summary = pipeline.summarize(config, results)
    return planned, outcomes, results, summary


def test_bacnet_pi_gives_the_builtin_pids_itae_per_scenario(assessed):
    planned, outcomes, results, _ = assessed
    for scenario, outcome, result in zip(planned["scenarios"], outcomes, results, strict=True):
        assert outcome.state == live.DONE, outcome.error
        itae = result["tested"]["kpis"]["itae"]
        assert itae == pytest.approx(builtin_itae(planned["config"], scenario), rel=0.02)


def test_the_bacnet_assessment_has_eta_and_a_suggestion_like_any_run(assessed):
    _, _, results, summary = assessed
    assert summary["n_scenarios"] == 4
    judged = [r for r in results if r["status"] == "ok" and r.get("eta") is not None]
    assert judged and all(0 < r["eta"] <= 1.5 for r in judged)
    assert summary["eta"]["min"] <= summary["eta"]["mean"] <= summary["eta"]["max"]
    assert summary["suggestion"]["kp"] > 0 and "checks" in summary["suggestion"]


def test_the_device_shows_the_model_units():
    assert engineering_units("K") == "degreesKelvin"
    assert engineering_units("degC") == "degreesCelsius"
    assert engineering_units("m3/s") == "cubicMetersPerSecond"
    assert engineering_units(None) == "noUnits"
    assert engineering_units("furlong") == "noUnits"


def _one_scenario(
    port: int, config: dict, controller_args: tuple[str, ...], restart=None, local=None
):
    planned = pipeline.plan(config)
    cfg = load_config(planned["config"], check_model=False)
    scenario = planned["scenarios"][0]
    local = local or free_udp_port()
    procs = []
    with bacnet_loop.device_for(cfg) as device:
        procs.append(start_controller(port, local, *controller_args))
        # The test's own supervision, beside the loop as a plant's is: a controller that
        # exited is started again a second later (a controller takes its time to come back),
        # while the loop waits for its writes. Inside the loop's tick, the restart would hold
        # the loop between two steps instead, where no wait for a write is measured.
        done = threading.Event()

        def supervise():
            while not done.wait(0.05):
                if procs[-1].poll() is not None:
                    if not done.wait(1.0):
                        procs.append(start_controller(port, local, *restart))
                    return

        supervisor = threading.Thread(target=supervise, daemon=True)
        if restart is not None:
            supervisor.start()
        try:
            outcome = bacnet_loop.run_bacnet(cfg, scenario, device)
        finally:
            done.set()
            if supervisor.is_alive():
                supervisor.join(timeout=30)
            for p in procs:
                stop(p)
    return planned, scenario, outcome, procs


def test_a_controller_that_stops_writing_ends_its_scenario_with_the_reason():
    port = free_udp_port()
    config = bacnet_config(port, window=60.0, n=1, step_timeout=2)
    _, _, outcome, _ = _one_scenario(port, config, ("--stop-after", "12"))
    assert outcome.state == live.TIMED_OUT
    assert outcome.error["code"] == live.TIMEOUT
    assert outcome.step == 11  # the steps it wrote for after its first write, no more
    assert "step_timeout" in outcome.error["message"]
    assert "analog-output 1" in outcome.error["message"]


def test_a_controller_in_hold_mode_that_stops_writing_is_timed_out_too():
    port = free_udp_port()
    config = bacnet_config(port, window=60.0, n=1, step_timeout=1.5, sampling="hold")
    _, _, outcome, _ = _one_scenario(port, config, ("--stop-after", "5"))
    assert outcome.state == live.TIMED_OUT and outcome.error["code"] == live.TIMEOUT
    assert "stopped writing" in outcome.error["message"]
    assert 5 <= outcome.step < 60


def test_a_restart_of_the_controller_mid_scenario_is_survived_and_named():
    port = free_udp_port()
    config = bacnet_config(port, window=60.0, n=1, step_timeout=20)
    planned, scenario, outcome, procs = _one_scenario(
        port, config, ("--exit-after", "25"), restart=("--read", "poll")
    )
    assert len(procs) == 2 and procs[0].returncode == 0
    assert outcome.state == live.DONE, outcome.error
    assert any("restart" in w for w in outcome.tested["warnings"])
    # the restarted PI starts bumpless from the output it finds: close to the unbroken run
    itae = outcome.tested["tested"]["kpis"]["itae"]
    assert itae == pytest.approx(builtin_itae(planned["config"], scenario), rel=0.05)


def test_the_setpoint_is_written_to_the_controllers_own_object_where_it_keeps_one():
    """A DDC that controls to a setpoint object of its own: the plant writes each scenario's
    setpoint there (WriteProperty to the controller's device), and the controller, which reads
    only its own object, follows the step as the built-in PID does. Without the write its object
    stays at its start value and the ITAE is a third off the built-in PID's."""
    port, local = free_udp_port(), free_udp_port()
    target = {"address": f"127.0.0.1:{local}", "object": "analog-value,7", "priority": 8}
    config = bacnet_config(port, window=60.0, n=1, setpoint_object=target)
    planned, scenario, outcome, _ = _one_scenario(
        port, config, ("--own-setpoint", "7"), local=local
    )
    assert outcome.state == live.DONE, outcome.error
    itae = outcome.tested["tested"]["kpis"]["itae"]
    assert itae == pytest.approx(builtin_itae(planned["config"], scenario), rel=0.02)


def test_a_setpoint_object_nobody_answers_for_ends_the_scenario_with_the_reason():
    port, local = free_udp_port(), free_udp_port()
    target = {"address": f"127.0.0.1:{free_udp_port()}", "object": "analog-value,7"}
    config = bacnet_config(port, window=60.0, n=1, setpoint_object=target)
    _, _, outcome, _ = _one_scenario(port, config, (), local=local)
    assert outcome.state != live.DONE
    assert "could not write the setpoint" in outcome.error["message"]
    assert "analog-value,7" in outcome.error["message"]


def test_a_taken_port_is_named():
    port = free_udp_port()
    cfg = load_config(bacnet_config(port, n=1), check_model=False)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
        with pytest.raises(BacnetError, match=f"UDP port {port}"):
            bacnet_loop.device_for(cfg).open()


def test_overlapping_instances_and_bad_addresses_are_config_errors():
    config = bacnet_config(47808, n=1, objects={"disturbances": 100}, address="1.2.3")
    with pytest.raises(ConfigError) as err:
        load_config(config)
    pointers = {issue.pointer for issue in err.value.issues}
    assert {"/controller/address", "/controller/objects/clock"} <= pointers


def test_timeouts_wait_no_longer_than_stated():
    """The channel never sleeps past the silence limit: a hold-mode wait with a long step ends
    at the limit (checked on a fake clock, no wall time)."""
    now = [0.0]

    class Device:
        last_write = 0.0
        writes = 0

        def open(self):
            return self

        def start_run(self, **kw):
            pass

        def publish(self, **kw):
            return 0

        def wait_write(self, after, timeout):
            return True

        def output(self):
            return 1.0

        def end_run(self):
            pass

    cfg = load_config(bacnet_config(47808, n=1, step_timeout=3, pacing=0.01, sampling="hold"))
    channel = bacnet_loop.BacnetChannel(
        Device(), cfg.bacnet(), clock=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s)
    )
    info = live.SessionInfo(
        0, 10, 1.0, 100.0, 0, 100, "direct", 3, 30, None, {"r": 1, "y": 1, "u": 1}
    )
    channel.begin(info)  # the controller's first write came at once
    channel.publish(live.Observation(0, 100.0, 1.0, 1.0, {}, 1.0), [])
    answer = channel.receive(0, 3)  # the step lasts 100 s of wall time; the limit is 3 s
    assert answer.kind == "timeout" and now[0] <= 3.0 + 1e-2
