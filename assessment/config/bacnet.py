"""The BACnet section of a config (``controller.type: "bacnet"``): typed, and its checks.

The JSON Schema (``config/schema/config.schema.json``, ``$defs/controller_bacnet``) gives every
field its default; this module turns the filled-in section into a frozen :class:`BacnetConfig`
and finds what the schema cannot state: two objects of one type on the same instance number
(the further outputs and the disturbances take consecutive instances from their first one),
an address that is not an IPv4 address, a ``setpoint_object`` address without a port.
"""

from __future__ import annotations

import ipaddress
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from assessment.errors import ConfigIssue

#: The BACnet object type of each role (the further outputs and disturbances: one per name).
OBJECT_TYPES = {
    "y": "analog-input",
    "outputs": "analog-input",
    "setpoint": "analog-value",
    "disturbances": "analog-value",
    "clock": "analog-value",
    "u": "analog-output",
    "run": "binary-value",
}


@dataclass(frozen=True)
class SetpointObject:
    """The controller's own setpoint object that Loopcheck writes r to: ``address`` host:port,
    ``object`` "analog-value,5", ``prop`` the property, ``priority`` 1..16 or None."""

    address: str
    object: str
    prop: str = "present-value"
    priority: int | None = None


@dataclass(frozen=True)
class BacnetConfig:
    """The plant as a BACnet/IP device and how the paced loop samples the controller.

    device_id/device_name: the device object; address (IPv4, optionally /prefix) and port: the
    UDP endpoint it binds; bbmd: host:port to register with as a foreign device, or None;
    objects: role -> instance number (see ``OBJECT_TYPES``); cov_increment: covIncrement of
    the analog objects; sampling: "hold" or "write"; pacing: simulated s per wall-clock s;
    step_timeout/connect_timeout: s of silence that end a scenario; setpoint_object: where the
    DDC keeps its own setpoint, or None; u_min/u_max (%), action: as for any controller.
    """

    device_id: int
    device_name: str
    address: str
    port: int
    bbmd: str | None
    objects: Mapping[str, int]
    cov_increment: float
    sampling: str
    pacing: float
    step_timeout: float
    connect_timeout: float
    setpoint_object: SetpointObject | None
    u_min: float
    u_max: float
    action: str

    @property
    def endpoint(self) -> str:
        """The device's BACnet/IP address as bacpypes3 takes it: host[/prefix]:port."""
        return f"{self.address}:{self.port}"

    @property
    def host(self) -> str:
        return self.address.split("/", 1)[0]

    def instances(self, outputs: Sequence[str], disturbances: Sequence[str]) -> dict:
        """Role or name -> (object type, instance): y, each further output, setpoint, each
        disturbance, clock, u, run."""
        o = self.objects
        out = {"y": ("analog-input", o["y"])}
        out.update({name: ("analog-input", o["outputs"] + i) for i, name in enumerate(outputs)})
        out["setpoint"] = ("analog-value", o["setpoint"])
        out.update(
            {name: ("analog-value", o["disturbances"] + i) for i, name in enumerate(disturbances)}
        )
        out["clock"] = ("analog-value", o["clock"])
        out["u"] = ("analog-output", o["u"])
        out["run"] = ("binary-value", o["run"])
        return out


def bacnet_config(c: Mapping[str, Any]) -> BacnetConfig:
    """The typed section of a filled-in ``controller`` of type bacnet."""
    sp = c.get("setpoint_object")
    return BacnetConfig(
        device_id=int(c["device_id"]),
        device_name=str(c["device_name"]),
        address=str(c["address"]),
        port=int(c["port"]),
        bbmd=c.get("bbmd"),
        objects={k: int(v) for k, v in c["objects"].items()},
        cov_increment=float(c["cov_increment"]),
        sampling=str(c["sampling"]),
        pacing=float(c["pacing"]),
        step_timeout=float(c["step_timeout"]),
        connect_timeout=float(c["connect_timeout"]),
        setpoint_object=None
        if sp is None
        else SetpointObject(
            address=sp["address"],
            object=sp["object"],
            prop=sp.get("property", "present-value"),
            priority=sp.get("priority"),
        ),
        u_min=float(c.get("u_min", 0.0)),
        u_max=float(c.get("u_max", 100.0)),
        action=c.get("action", "direct"),
    )


def bacnet_issues(
    c: Mapping[str, Any], outputs: Sequence[str], disturbances: Sequence[str]
) -> list[ConfigIssue]:
    """What the schema cannot say about a filled-in bacnet section (pointers under
    /controller)."""
    issues = _address_issues(c)
    cfg = bacnet_config(c)
    taken: dict[tuple[str, int], str] = {}
    for role, (kind, instance) in cfg.instances(outputs, disturbances).items():
        key = "outputs" if role in outputs else "disturbances" if role in disturbances else role
        if instance > 4194302:
            issues.append(
                ConfigIssue(
                    f"/controller/objects/{key}",
                    f"{role} would be {kind} {instance}, past the highest instance 4194302",
                )
            )
        other = taken.get((kind, instance))
        if other is not None:
            issues.append(
                ConfigIssue(
                    f"/controller/objects/{key}",
                    f"{role} and {other} would both be {kind} {instance}: give them different "
                    "instance numbers (further outputs and disturbances take one each from "
                    "their first)",
                )
            )
        taken[(kind, instance)] = role
    return issues


def _address_issues(c: Mapping[str, Any]) -> list[ConfigIssue]:
    issues = []
    try:
        ipaddress.IPv4Interface(c["address"])
    except ValueError:
        issues.append(
            ConfigIssue(
                "/controller/address",
                f"{c['address']!r} is not an IPv4 address (optionally with /prefix length), "
                "e.g. 127.0.0.1 or 192.168.1.20/24",
            )
        )
    for pointer, value in (
        ("/controller/bbmd", c.get("bbmd")),
        ("/controller/setpoint_object/address", (c.get("setpoint_object") or {}).get("address")),
    ):
        if value is not None and not _host_port(value):
            issues.append(ConfigIssue(pointer, f"{value!r} is not host:port, e.g. 10.0.0.5:47808"))
    return issues


def _host_port(text: str) -> bool:
    host, _, port = text.rpartition(":")
    return bool(host) and port.isdigit() and 0 < int(port) < 65536
