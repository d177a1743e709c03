"""A DDC controller over BACnet: the round trip of one step and the highest pace on time.

    .venv/bin/python bench/bench_bacnet.py [--round-trips 300] [--window 60]
        [--factors 10 20 50 100 200 500]

1. Round trip: the plant's device (``assessment.loop.bacnet_device``, its own thread) and a
   bacpypes3 client in this process on 127.0.0.1 with distinct UDP ports; one step of a DDC
   controller is a WriteProperty of u (confirmed) and a ReadProperty of y. Median, 99th
   percentile and the worst.
2. Pace: one scenario of the reheater's pump loop (``--window`` s after the step, h = 1 s) run
   by the paced loop with the test suite's PI (tests/bacnet_controller.py, COV, a process of its
   own) at each factor, lock-step (``sampling: "write"``) and held (``"hold"``). Per run: the
   wall time of a step, steps late (values out more than a quarter step after their time), the
   largest lag, and the ITAE against the built-in PID's. The loop keeps on time at a factor
   when no step is late; held sampling is right when its ITAE stays within 2 %.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from assessment import pipeline  # noqa: E402
from assessment.config.loading import load_config  # noqa: E402
from assessment.loop import bacnet_loop  # noqa: E402
from tests.assessment.configs import bacnet_config  # noqa: E402
from tests.bacnet_controller import free_udp_port, start_controller, stop  # noqa: E402


def round_trips(n: int) -> list[float]:
    """Seconds of n steps of write u + read y against the device."""
    import argparse as ap

    from bacpypes3.app import Application
    from bacpypes3.pdu import Address
    from bacpypes3.primitivedata import ObjectIdentifier, Real

    port = free_udp_port()
    cfg = load_config(bacnet_config(port, n=1), check_model=False)
    device = bacnet_loop.device_for(cfg).open()
    device.start_run(t=0.0, r=295.0, y=294.0, u=20.0, values={})

    async def client() -> list[float]:
        app = Application.from_args(
            ap.Namespace(
                name="bench",
                instance=47299,
                address=f"127.0.0.1:{free_udp_port()}",
                network=0,
                vendoridentifier=999,
                foreign=None,
                ttl=30,
                bbmd=None,
            )
        )
        where = Address(f"127.0.0.1:{port}")
        u_id, y_id = ObjectIdentifier("analog-output,1"), ObjectIdentifier("analog-input,1")
        times = []
        for k in range(n + 10):
            began = time.perf_counter()
            await app.write_property(where, u_id, "present-value", Real(20.0 + k % 50), priority=8)
            await app.read_property(where, y_id, "present-value")
            if k >= 10:  # the first ones warm up
                times.append(time.perf_counter() - began)
        app.close()
        return times

    try:
        return asyncio.run(client())
    finally:
        device.close()


def paced(factor: float, sampling: str, window: float) -> dict:
    port = free_udp_port()
    config = bacnet_config(port, n=1, window=window, pacing=factor, sampling=sampling)
    planned = pipeline.plan(config)
    cfg = load_config(planned["config"], check_model=False)
    scenario = planned["scenarios"][0]
    builtin = {**planned["config"], "controller": {"type": "pid", "kp": 1.2, "ti": 130.0}}
    itae_pid = pipeline.run_tested(builtin, scenario)["tested"]["kpis"]["itae"]
    device = bacnet_loop.device_for(cfg)
    channels = []
    proc = start_controller(port, free_udp_port())
    try:
        began = time.perf_counter()
        outcome = bacnet_loop.run_bacnet(
            cfg, scenario, device, wrap=lambda ch: channels.append(ch) or ch
        )
        wall = time.perf_counter() - began
    finally:
        stop(proc)
        device.close()
    ch = channels[0]
    itae = (outcome.tested.get("tested") or {}).get("kpis", {}).get("itae")
    return {
        "factor": factor,
        "sampling": sampling,
        "state": outcome.state,
        "step_ms": 1000.0 / factor,
        "late": ch.late,
        "steps": ch.steps,
        "max_lag_ms": ch.max_lag * 1000.0,
        "wall": wall,
        "itae_dev": None if itae is None else (itae / itae_pid - 1.0) * 100.0,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--round-trips", type=int, default=300)
    p.add_argument("--window", type=float, default=60.0)
    p.add_argument("--factors", type=float, nargs="+", default=[10, 20, 50, 100, 200, 500])
    args = p.parse_args()

    times = sorted(round_trips(args.round_trips))
    q = statistics.quantiles(times, n=100)
    print(f"round trip of one step (write u, read y), {len(times)} steps on 127.0.0.1:")
    print(
        f"  median {statistics.median(times) * 1000:.2f} ms, p99 {q[98] * 1000:.2f} ms, "
        f"worst {times[-1] * 1000:.2f} ms"
    )
    print()
    print(
        "| factor | sampling | step (ms) | late steps | largest lag (ms) | wall (s) | ITAE vs built-in |"
    )
    print("|---|---|---|---|---|---|---|")
    on_time = {"write": None, "hold": None}
    for factor in args.factors:
        for sampling in ("write", "hold"):
            r = paced(factor, sampling, args.window)
            dev = "-" if r["itae_dev"] is None else f"{r['itae_dev']:+.3f} %"
            print(
                f"| {factor:g} | {sampling} | {r['step_ms']:.1f} | {r['late']} of {r['steps']} | "
                f"{r['max_lag_ms']:.1f} | {r['wall']:.2f} | {dev} ({r['state']}) |",
                flush=True,
            )
            good = r["state"] == "done" and (
                r["late"] == 0 if sampling == "write" else abs(r["itae_dev"] or 99) <= 2.0
            )
            if good:
                on_time[sampling] = factor
    print()
    print(f"highest factor with no late step, lock-step sampling: {on_time['write']}")
    print(f"highest factor whose held sampling stays within 2 % ITAE: {on_time['hold']}")


if __name__ == "__main__":
    main()
