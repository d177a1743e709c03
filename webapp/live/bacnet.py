"""Live sessions whose controller is a DDC controller over BACnet (``controller.type: "bacnet"``).

Such a session is a live session like any other (``flow``): the same records, states, resume
and restart, the same page. Only its tested run differs: the worker's sandboxed child opens the
plant's BACnet device (``assessment.loop.bacnet_loop``) and the paced loop samples what the
controller writes there, while every step is mirrored into the session's store
(:class:`Mirror`), so the pages show its state and trajectory as they do for HTTP, and a
cancel or stop sent through the store ends it.

One device endpoint (address and UDP port) serves one session at a time: the sessions of a
BACnet assessment run one after another, each waiting (queued) for the endpoint's claim in the
store, which its loop renews and releases (``claim_endpoint``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from assessment.config.loading import load_config
from assessment.loop import live
from webapp.live import store as livestore

#: Seconds a claim on a device endpoint lasts without renewal (a lost worker frees it then).
CLAIM_S = 30.0
#: Seconds between looks at a claimed endpoint while a session waits for it.
WAIT_S = 1.0


def endpoint_key(config: dict) -> str:
    c = config["controller"]
    return f"bacnet:{c['address'].split('/', 1)[0]}:{c['port']}"


def claim_endpoint(store: livestore.LiveStore, config: dict, owner: str, still_wanted) -> bool:
    """Wait until the session ``owner`` holds the endpoint of ``config``'s device; False when
    ``still_wanted()`` says the session no longer waits (cancelled, restarted)."""
    key = endpoint_key(config)
    while not store.claim(key, owner, CLAIM_S):
        if not still_wanted():
            return False
        time.sleep(WAIT_S)
    return True


class Mirror:
    """The BACnet channel with every step copied into the session's store channel."""

    def __init__(self, primary, mirror: livestore.StoreChannel):
        self.primary, self.mirror = primary, mirror

    @property
    def info(self) -> live.SessionInfo | None:
        return self.mirror.info

    def outputs(self, values) -> None:
        self.primary.outputs(values)

    def begin(self, info: live.SessionInfo) -> None:
        self.mirror.begin(info)
        self.primary.begin(info)

    def publish(self, observation: live.Observation, completed: Sequence[live.Row]) -> None:
        self.primary.publish(observation, completed)
        self.mirror.publish(observation, completed)

    def receive(self, step: int, timeout: float) -> live.Answer:
        answer = self.primary.receive(step, timeout)
        if answer.kind == "u":
            self.mirror.answered_elsewhere()
        return answer

    def end(self, outcome: live.LiveOutcome, completed: Sequence[live.Row]) -> None:
        try:
            self.primary.end(outcome, completed)
        finally:
            self.mirror.end(outcome, completed)


def drive(
    config: dict, scenario: dict, channel: livestore.StoreChannel, replay: Sequence[float]
) -> live.LiveOutcome:
    """The tested run of a BACnet session in the sandbox's child: the device opened on the
    endpoint this session holds, the loop mirrored into ``channel``'s store."""
    from assessment.loop import bacnet_loop, sandbox  # FMU and BACnet code: in workers only

    cfg = load_config(config, check_model=False)
    store, sid, attempt = channel.store, channel.sid, channel.attempt
    key, owner = endpoint_key(config), f"{sid}:{attempt}"

    def tick() -> live.Answer | None:
        sandbox.beat()  # waiting for the controller is progress, not a hung FMU
        store.claim(key, owner, CLAIM_S)
        return store.poll(sid, attempt)

    device = bacnet_loop.device_for(cfg)
    try:
        return bacnet_loop.run_bacnet(
            cfg,
            scenario,
            device,
            replay=replay,
            tick=tick,
            wrap=lambda primary: Mirror(primary, channel),
        )
    finally:
        device.close()
        store.release(key, owner)
