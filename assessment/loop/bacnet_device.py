"""The simulated plant as a BACnet/IP device (bacpypes3), for a DDC controller in the loop.

Objects (instance numbers from the config's ``controller.objects``, see
``assessment.config.bacnet``):

=================  ===========================================  =================================
object             what                                         who writes it
=================  ===========================================  =================================
device             ``device_id``, ``device_name``               -
analog-input       y, then one per further output               the plant
analog-value       the setpoint r, then one per disturbance     the plant
analog-value       the simulated time (s), at every step        the plant
analog-output      u (%), commandable: a priority array         the controller (any priority)
binary-value       run: active while a scenario runs            the plant
=================  ===========================================  =================================

Present values are in the units the model description gives its variables (BACnet engineering
units: K -> degrees-kelvin, ...; ``engineering_units``); u is in percent. The analog objects
report COV to SubscribeCOV subscribers (lifetime as the subscriber asks; ``covIncrement`` from
the config, writable), and ReadProperty, ReadPropertyMultiple and WriteProperty are served.

The device runs bacpypes3's asyncio application in a thread of its own; :class:`PlantDevice`
is its thread-safe face for the loop (``assessment.loop.bacnet_loop``): set the values of a
step, wait for the controller's next write, read the output it commands. A write of u outside
the output's limits (or not a number) is refused with the BACnet error value-out-of-range, so
the loop never applies it. Every write to the output's present value counts, a relinquish
(NULL) too: the loop tells a silent controller by the time since the last one.
"""

from __future__ import annotations

import argparse
import asyncio
import errno
import math
import socket
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from bacpypes3.app import Application
from bacpypes3.basetypes import PriorityValue
from bacpypes3.errors import PropertyError
from bacpypes3.local.analog import AnalogInputObject, AnalogOutputObject, AnalogValueObject
from bacpypes3.local.binary import BinaryValueObject
from bacpypes3.pdu import Address
from bacpypes3.primitivedata import Null, ObjectIdentifier, Real

from assessment.config.bacnet import BacnetConfig
from assessment.errors import LoopcheckError
from assessment.measured.units import canonical

#: The vendor identifier the device reports (bacpypes3's sample vendor: none is registered).
VENDOR_ID = 999

#: The engineering unit of each unit of ``assessment.measured.units`` (by its canonical name).
_UNITS = {
    "K": "degreesKelvin",
    "degC": "degreesCelsius",
    "degF": "degreesFahrenheit",
    "%": "percent",
    "1": "noUnits",
    "m3/s": "cubicMetersPerSecond",
    "m3/h": "cubicMetersPerHour",
    "l/s": "litersPerSecond",
    "l/min": "litersPerMinute",
    "l/h": "litersPerHour",
    "kg/s": "kilogramsPerSecond",
    "kg/h": "kilogramsPerHour",
    "W": "watts",
    "kW": "kilowatts",
    "MW": "megawatts",
    "Pa": "pascals",
    "hPa": "hectopascals",
    "kPa": "kilopascals",
    "mbar": "millibars",
    "bar": "bars",
    "s": "seconds",
    "min": "minutes",
    "h": "hours",
    "m": "meters",
    "mm": "millimeters",
}


class BacnetError(LoopcheckError):
    """The device cannot be set up (its port is taken, its address is not this machine's) or
    a write to the controller's own setpoint object failed."""

    code = "bacnet_error"


def engineering_units(unit: str | None) -> str:
    """The BACnet engineering unit of an FMU unit ("K" -> "degreesKelvin"); noUnits when the
    unit is missing or not in the table."""
    try:
        name = canonical(unit)
    except LoopcheckError:
        return "noUnits"
    return _UNITS.get(name or "", "noUnits")


@dataclass(frozen=True)
class Point:
    """One object of the device: ``role`` (y, setpoint, clock, u, run, or the FMU variable of
    a further output or disturbance), its object type and instance, units and description."""

    role: str
    kind: str
    instance: int
    units: str
    description: str


def points(
    cfg: BacnetConfig,
    *,
    y: str,
    outputs: Sequence[str] = (),
    disturbances: Sequence[str] = (),
    units: Mapping[str, str | None] | None = None,
) -> list[Point]:
    """The device's objects for a loop whose y is FMU variable ``y``; ``units`` maps FMU
    variables to their units (the setpoint takes y's)."""
    units = units or {}
    what = {
        "y": f"controlled variable ({y})",
        "setpoint": f"setpoint of {y}",
        "clock": "simulated time",
        "u": "controller output",
        "run": "a scenario runs",
    }
    unit_of = {"y": units.get(y), "setpoint": units.get(y), "clock": "s", "u": "%"}
    out = []
    for role, (kind, instance) in cfg.instances(outputs, disturbances).items():
        out.append(
            Point(
                role=role,
                kind=kind,
                instance=instance,
                units=engineering_units(unit_of.get(role, units.get(role))),
                description=what.get(role, role),
            )
        )
    return out


def _probe(host: str, port: int) -> None:
    """Fail clearly when the UDP port is taken or the address is not this machine's: bacpypes3
    binds with SO_REUSEPORT and retries a failed bind forever, so neither would show."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise BacnetError(
                f"UDP port {port} on {host} is in use (another BACnet device or session on "
                "this machine): give controller.port another port or stop the other one",
                code="bacnet_port_in_use",
            ) from exc
        raise BacnetError(
            f"cannot bind the BACnet device to {host}:{port}: {exc.strerror}: controller.address "
            "must be an address of this machine",
            code="bacnet_bind_failed",
        ) from exc
    finally:
        sock.close()


class PlantDevice:
    """The plant's BACnet/IP device in a thread of its own (see the module docstring).

    ``cfg`` the config's BACnet section; ``objects`` from :func:`points`. ``open`` binds and
    starts it, ``close`` stops it; both are idempotent. The other methods are called from the
    loop's thread.
    """

    def __init__(self, cfg: BacnetConfig, objects: Sequence[Point]):
        self.cfg = cfg
        self.points = {p.role: p for p in objects}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._app = None
        self._objects: dict[str, object] = {}
        self._written = threading.Condition()
        self.writes = 0  # writes to u's present value since open
        self.last_write: float | None = None  # time.monotonic() of the last one
        self.subscriptions = 0  # SubscribeCOV requests since open (renewals included)
        self.subscribers: set[str] = set()  # addresses that subscribed
        self._limits = (cfg.u_min, cfg.u_max)
        self._setpoint_sent: float | None = None

    # ---------------------------------------------------------------- life

    def open(self) -> PlantDevice:
        if self._loop is not None:
            return self
        _probe(self.cfg.host, self.cfg.port)
        loop = asyncio.new_event_loop()
        thread = threading.Thread(target=loop.run_forever, name="bacnet-device", daemon=True)
        thread.start()
        self._loop, self._thread = loop, thread
        try:
            self._call(self._build())
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        loop, thread = self._loop, self._thread
        if loop is None:
            return
        if self._app is not None:
            try:
                self._call(self._shutdown(), timeout=5.0)
            except Exception:  # noqa: BLE001 - closing a broken device must not raise
                pass
        loop.call_soon_threadsafe(loop.stop)
        if thread is not None:
            thread.join(timeout=5.0)
        loop.close()
        self._loop = self._thread = self._app = None
        self._objects = {}

    def __enter__(self) -> PlantDevice:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _call(self, coro, timeout: float = 10.0):
        assert self._loop is not None
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    async def _build(self) -> None:
        args = argparse.Namespace(
            name=self.cfg.device_name,
            instance=self.cfg.device_id,
            address=self.cfg.endpoint,
            network=0,
            vendoridentifier=VENDOR_ID,
            foreign=self.cfg.bbmd,
            ttl=30,
            bbmd=None,
        )
        device = self

        class PlantApplication(Application):
            async def do_SubscribeCOVRequest(self, apdu):
                await super().do_SubscribeCOVRequest(apdu)
                device.subscriptions += 1
                device.subscribers.add(str(apdu.pduSource))

        self._app = PlantApplication.from_args(args)
        for p in self.points.values():
            obj = self._make(p)
            self._objects[p.role] = obj
            self._app.add_object(obj)
        await asyncio.sleep(0)  # let the datagram endpoints come up

    async def _shutdown(self) -> None:
        self._app.close()
        await asyncio.sleep(0)

    def _make(self, p: Point):
        common = {
            "objectIdentifier": (p.kind, p.instance),
            "objectName": p.role,
            "description": p.description,
            "statusFlags": [0, 0, 0, 0],
        }
        if p.kind == "binary-value":
            return BinaryValueObject(**common, presentValue="inactive")
        analog = {**common, "units": p.units, "covIncrement": self.cfg.cov_increment}
        if p.kind == "analog-output":
            u0 = self.cfg.u_min
            return _output_class(self)(
                **analog,
                presentValue=u0,
                relinquishDefault=u0,
                minPresValue=self.cfg.u_min,
                maxPresValue=self.cfg.u_max,
            )
        cls = AnalogInputObject if p.kind == "analog-input" else AnalogValueObject
        return cls(**analog, presentValue=0.0)

    # ---------------------------------------------------------------- the loop's side

    def start_run(self, *, t: float, r: float, y: float, u: float, values: Mapping[str, float]):
        """A scenario starts: the output relinquished to ``u`` (every priority cleared), the
        setpoint the plant settled at, y and the other values, the clock at ``t``, then run
        active."""
        self._call(self._start(t, r, y, u, values))

    async def _start(self, t, r, y, u, values) -> None:
        await self._send_setpoint(r)
        ao = self._objects["u"]
        ao.relinquishDefault = float(u)
        for i in range(16):
            if ao.priorityArray[i].null is None:
                ao.priorityArray[i] = PriorityValue(null=())
        ao.recalculating()
        self._set(values)
        self._set({"setpoint": r, "y": y, "clock": t})
        self._objects["run"].presentValue = "active"

    def publish(self, *, t: float, r: float, y: float, values: Mapping[str, float]) -> int:
        """The values of one step (disturbances and further outputs, the setpoint, y, then the
        clock, in this order); the count of writes so far (see :meth:`wait_write`)."""
        with self._written:
            seen = self.writes
        self._call(self._publish(t, r, y, values))
        return seen

    async def _publish(self, t, r, y, values) -> None:
        await self._send_setpoint(r)
        self._set(values)
        self._set({"setpoint": r, "y": y, "clock": t})

    def end_run(self) -> None:
        """The scenario is over: run inactive."""
        if self._loop is not None:
            self._call(self._end())

    async def _end(self) -> None:
        self._objects["run"].presentValue = "inactive"

    def _set(self, values: Mapping[str, float]) -> None:
        for role, value in values.items():
            obj = self._objects.get(role)
            if obj is not None and math.isfinite(value):
                obj.presentValue = float(value)

    async def _send_setpoint(self, r: float) -> None:
        target = self.cfg.setpoint_object
        if target is None or r == self._setpoint_sent:
            return
        try:
            await asyncio.wait_for(
                self._app.write_property(
                    Address(target.address),
                    ObjectIdentifier(target.object),
                    target.prop,
                    Real(float(r)),
                    priority=target.priority,
                ),
                timeout=5.0,
            )
        except Exception as exc:  # noqa: BLE001 - any failure of the write is the reason
            raise BacnetError(
                f"could not write the setpoint {r:g} to {target.object} {target.prop} at "
                f"{target.address}: {exc or type(exc).__name__}",
                code="bacnet_setpoint_write",
            ) from exc
        self._setpoint_sent = r

    def wait_write(self, after: int, timeout: float) -> bool:
        """Whether the controller wrote u more than ``after`` times in all, waiting at most
        ``timeout`` seconds."""
        with self._written:
            return self._written.wait_for(lambda: self.writes > after, timeout=max(timeout, 0.0))

    def output(self) -> float:
        """The output u (%) the controller commands now: the analog-output's present value
        (its highest priority written, else the relinquish default)."""
        return float(self._call(self._read_output()))

    async def _read_output(self) -> float:
        return self._objects["u"].presentValue

    def _wrote(self) -> None:
        with self._written:
            self.writes += 1
            self.last_write = time.monotonic()
            self._written.notify_all()

    def in_limits(self, value) -> bool:
        lo, hi = self._limits
        return value is None or (
            isinstance(value, float) and math.isfinite(value) and lo <= value <= hi
        )


def _output_class(device: PlantDevice):
    """The commandable analog-output of u, counting every write and refusing values outside
    the limits."""

    class OutputObject(AnalogOutputObject):
        async def write_property(self, attr, value, index=None, priority=None):
            if isinstance(attr, int):
                attr = self._property_identifier_class(attr).attr
            present = attr == "presentValue"
            if present and not device.in_limits(_number(value)):
                raise PropertyError("valueOutOfRange")
            await super().write_property(attr, value, index, priority)
            if present:
                device._wrote()

    return OutputObject


def _number(value) -> float | None:
    """The number a written value carries: None for a NULL (a relinquish), NaN if none."""
    if value is None or isinstance(value, Null):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan
