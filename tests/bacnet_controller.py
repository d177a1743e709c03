"""A DDC controller stand-in for the BACnet tests: a PI on its own bacpypes3 device, a process
of its own that knows nothing of Loopcheck but the objects of the plant's device.

    python tests/bacnet_controller.py --device 127.0.0.1:47901 --local 127.0.0.1:47902 \\
        --kp 1.2 --ti 130 --h 1 [--read cov|poll] [--stop-after N] [--exit-after N]

It follows the plant's setpoint, y, u (the start output), the run state and the clock either
by COV (SubscribeCOV, unconfirmed notifications, ``--lifetime`` s, renewed by bacpypes3; on
each clock notification it reads the setpoint and y afresh with one ReadPropertyMultiple) or by
polling them with ReadPropertyMultiple every ``--poll-s`` s. When the run object goes active it
reads the start state, starts its PI bumpless (I = u0 - Kp e0) and writes the output it found;
whenever the clock moves while the run is active it runs one PI sample and writes u to the
analog output at ``--priority``. The PI is the textbook positional form with clamping
anti-windup; one that first sees a clock while running (a restart mid-scenario) starts from
the output it finds. With
``--own-setpoint N`` it hosts analog-value N and controls to that setpoint, which the plant
writes. ``--stop-after`` stops writing (the process stays) and ``--exit-after`` exits after
that many writes; ``ready`` is printed once it listens.
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import subprocess
import sys

from bacpypes3.app import Application
from bacpypes3.local.analog import AnalogValueObjectCmd
from bacpypes3.pdu import Address
from bacpypes3.primitivedata import ObjectIdentifier, Real

ROLES = ("setpoint", "y", "u", "run", "clock")  # subscribed in this order: the clock last


class PI:
    """u = clamp(Kp e + I); I += Kp h / Ti e unless the output is saturated and e drives it
    further; e = r - y (direct) or y - r (reverse)."""

    def __init__(self, kp, ti, h, u_min, u_max, sign, *, r0, y0, u0):
        self.kp, self.ci, self.lo, self.hi, self.sign = kp, kp * h / ti, u_min, u_max, sign
        self.i = min(max(u0, u_min), u_max) - kp * sign * (r0 - y0)

    def step(self, r: float, y: float) -> float:
        e = self.sign * (r - y)
        v = self.kp * e + self.i
        u = min(max(v, self.lo), self.hi)
        if not ((v > self.hi and e > 0) or (v < self.lo and e < 0)):
            self.i += self.ci * e
        return u


class Controller:
    def __init__(self, args):
        self.args = args
        self.app = Application.from_args(
            argparse.Namespace(
                name="test-ddc",
                instance=args.instance,
                address=args.local,
                network=0,
                vendoridentifier=999,
                foreign=None,
                ttl=30,
                bbmd=None,
            )
        )
        self.device = Address(args.device)
        self.ids = {
            "setpoint": ObjectIdentifier(f"analog-value,{args.setpoint}"),
            "y": ObjectIdentifier(f"analog-input,{args.y}"),
            "u": ObjectIdentifier(f"analog-output,{args.u}"),
            "run": ObjectIdentifier(f"binary-value,{args.run}"),
            "clock": ObjectIdentifier(f"analog-value,{args.clock}"),
        }
        self.own = None
        if args.own_setpoint is not None:
            self.own = AnalogValueObjectCmd(
                objectIdentifier=("analog-value", args.own_setpoint),
                objectName="setpoint",
                presentValue=0.0,
                units="noUnits",
                statusFlags=[0, 0, 0, 0],
                covIncrement=0.0,
            )
            self.app.add_object(self.own)
        self.values: dict[str, object] = {}
        self.pi: PI | None = None
        self.running = False
        self.writes = 0
        self.queue: asyncio.Queue = asyncio.Queue()

    def setpoint(self) -> float | None:
        return None if self.own is None else float(self.own.presentValue)

    def _start(self, r, y, u) -> None:
        a = self.args
        sign = 1.0 if a.action == "direct" else -1.0
        self.pi = PI(a.kp, a.ti, a.h, a.u_min, a.u_max, sign, r0=r, y0=y, u0=u)

    async def write(self, u: float) -> None:
        await self.app.write_property(
            self.device, self.ids["u"], "present-value", Real(u), priority=self.args.priority
        )
        self.writes += 1
        if self.writes >= self.args.exit_after:
            print(f"exit after {self.writes} writes", flush=True)
            raise SystemExit(0)

    async def handle(self, name: str, value) -> None:
        if name == "run":
            active = str(value) in ("active", "1") or value == 1
            if active and not self.running and self.writes < self.args.stop_after:
                # the run starts: start bumpless from the state read now, and say so with a
                # first write of the output found (the plant waits for it before step 0)
                r, y, u = await self.measure(with_u=True)
                self._start(r, y, u)
                await self.write(u)
            self.running = active
            if not active:
                self.pi = None
        if name != "clock" or self.values.get("clock") == value:
            self.values[name] = value
            return
        self.values[name] = value
        if not self.running or self.writes >= self.args.stop_after:
            return
        if self.pi is None:  # came in mid-run (a restart): start from the output found
            r, y, u = await self.measure(with_u=True)
            self._start(r, y, u)
        r, y, _ = await self.measure()
        await self.write(self.pi.step(r, y))

    # ------------------------------------------------------------------ reading

    async def measure(self, with_u: bool = False) -> tuple[float, float, float | None]:
        """Setpoint, y (and u) read afresh in one ReadPropertyMultiple: COV notifications of
        different objects may be handled out of their order, and polled values may be a poll
        old."""
        names = ["y", "setpoint"] + (["u"] if with_u else [])
        spec = []
        for name in names:
            spec += [self.ids[name], ["present-value"]]
        got = await self.app.read_property_multiple(self.device, spec)
        values = {str(obj): float(value) for obj, _prop, _i, value in got}
        y = values[str(self.ids["y"])]
        r = self.setpoint() if self.own is not None else values[str(self.ids["setpoint"])]
        return r, y, values.get(str(self.ids["u"]))

    async def follow(self, name: str) -> None:
        while True:
            try:
                async with self.app.change_of_value(
                    self.device, self.ids[name], None, False, self.args.lifetime
                ) as scm:
                    while True:
                        prop, value = await scm.get_value()
                        if str(prop) == "present-value":
                            await self.queue.put((name, _plain(value)))
            except asyncio.CancelledError:
                raise
            except Exception:  # noqa: BLE001 - the device is away: subscribe again
                await asyncio.sleep(0.5)

    async def poll(self) -> None:
        spec = []
        for name in ROLES:
            spec += [self.ids[name], ["present-value"]]
        while True:
            try:
                got = await self.app.read_property_multiple(self.device, spec)
            except Exception:  # noqa: BLE001 - the device is away: try again
                await asyncio.sleep(self.args.poll_s)
                continue
            by_id = {str(obj): value for obj, _prop, _i, value in got}
            for name in ROLES:
                await self.queue.put((name, _plain(by_id.get(str(self.ids[name])))))
            await asyncio.sleep(self.args.poll_s)

    async def run(self) -> None:
        tasks = []
        if self.args.read == "cov":
            for name in ROLES:
                tasks.append(asyncio.create_task(self.follow(name)))
                await asyncio.sleep(0.05)  # the first notifications arrive in this order
        else:
            tasks.append(asyncio.create_task(self.poll()))
        print("ready", flush=True)
        try:
            while True:
                name, value = await self.queue.get()
                if value is not None:
                    await self.handle(name, value)
        finally:
            for t in tasks:
                t.cancel()


def _plain(value):
    """A number as float, an enumeration (binary present value) as its name."""
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", required=True, help="the plant's host:port")
    p.add_argument("--local", required=True, help="this controller's host:port")
    p.add_argument("--instance", type=int, default=47201)
    p.add_argument("--kp", type=float, required=True)
    p.add_argument("--ti", type=float, required=True)
    p.add_argument("--h", type=float, required=True, help="the PI's sample time (s)")
    p.add_argument("--u-min", type=float, default=0.0)
    p.add_argument("--u-max", type=float, default=100.0)
    p.add_argument("--action", choices=("direct", "reverse"), default="direct")
    p.add_argument("--read", choices=("cov", "poll"), default="cov")
    p.add_argument("--poll-s", type=float, default=0.02)
    p.add_argument("--lifetime", type=int, default=60)
    p.add_argument("--priority", type=int, default=8)
    p.add_argument("--own-setpoint", type=int, default=None)
    p.add_argument("--stop-after", type=int, default=sys.maxsize)
    p.add_argument("--exit-after", type=int, default=sys.maxsize)
    for name, default in (("y", 1), ("setpoint", 1), ("u", 1), ("run", 1), ("clock", 100)):
        p.add_argument(f"--{name}-instance", dest=name, type=int, default=default)
    args = p.parse_args(argv)

    async def go() -> None:
        await Controller(args).run()

    try:
        asyncio.run(go())
    except KeyboardInterrupt:
        pass
    return 0


# ---------------------------------------------------------------------- for the tests


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing holds now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_controller(
    device_port: int, local_port: int, *extra: str, kp: float = 1.2, ti: float = 130.0
) -> subprocess.Popen:
    """This controller in a process of its own on 127.0.0.1, once it listens."""
    proc = subprocess.Popen(
        [sys.executable, __file__, "--device", f"127.0.0.1:{device_port}"]
        + ["--local", f"127.0.0.1:{local_port}", "--kp", str(kp), "--ti", str(ti), "--h", "1"]
        + list(extra),
        stdout=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline().strip()
    if line != "ready":
        proc.kill()
        raise RuntimeError(f"the BACnet test controller did not start: {line!r}")
    return proc


def stop(proc: subprocess.Popen) -> None:
    """End a controller started by ``start_controller`` (by its own process handle)."""
    if proc.poll() is None:
        proc.terminate()
        proc.wait(timeout=10)


if __name__ == "__main__":
    sys.exit(main())
