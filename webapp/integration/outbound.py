"""Requests to the outside world that a user's URL names (webhooks), safe against SSRF.

``check(url)`` allows http and https only, https only in production (``LOOPCHECK_HTTPS``), no
credentials in the URL, and a host whose every address is public: loopback, private,
link-local, multicast, reserved and unspecified addresses are refused unless they lie in
``settings.WEBHOOK_ALLOWED_NETWORKS`` (an explicit list, empty by default). ``post`` connects to
the address that was checked (a name that resolves anew cannot move the request elsewhere),
with the host's name for the Host header and TLS, and follows no redirect.
"""

from __future__ import annotations

import http.client
import ipaddress
import socket
import ssl
import time
from dataclasses import dataclass
from urllib.parse import urlsplit

from django.conf import settings


class RefusedURL(ValueError):
    """A URL that Loopcheck does not send to, with the reason."""


@dataclass(frozen=True)
class Target:
    scheme: str
    host: str
    port: int
    path: str
    address: str


def _allowed_networks() -> list:
    return [ipaddress.ip_network(n, strict=False) for n in settings.WEBHOOK_ALLOWED_NETWORKS]


def _public(address) -> bool:
    return address.is_global and not address.is_multicast


def _addresses(host: str, port: int) -> list[str]:
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise RefusedURL(f"the host {host!r} does not resolve ({exc})") from None
    return sorted({info[4][0] for info in infos})


def check(url: str) -> Target:
    """The target of ``url`` if Loopcheck may send to it; RefusedURL with the reason."""
    parts = urlsplit(str(url).strip())
    scheme = parts.scheme.lower()
    if scheme not in ("http", "https"):
        raise RefusedURL(f"only http and https URLs, not {scheme or 'none'!r}")
    if settings.HTTPS and scheme != "https":
        raise RefusedURL("only https URLs in production (LOOPCHECK_HTTPS is on)")
    if parts.username or parts.password:
        raise RefusedURL("no user name or password in the URL: the body is signed")
    host = parts.hostname
    if not host:
        raise RefusedURL("the URL names no host")
    try:
        port = parts.port or (443 if scheme == "https" else 80)
    except ValueError:
        raise RefusedURL("the URL's port is not a number from 1 to 65535") from None
    allowed = _allowed_networks()
    addresses = _addresses(host, port)
    for text in addresses:
        address = ipaddress.ip_address(text.split("%")[0])
        if not _public(address) and not any(address in net for net in allowed):
            raise RefusedURL(
                f"{host} resolves to {address}, a loopback, private or reserved address: "
                "webhooks go to public addresses only (LOOPCHECK_WEBHOOK_ALLOWED_NETWORKS)"
            )
    path = (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
    return Target(scheme, host, port, path, addresses[0])


class _PinnedHTTPS(http.client.HTTPSConnection):
    """HTTPS to a checked address, with the host's name for SNI and the certificate."""

    def __init__(self, target: Target, timeout: float):
        super().__init__(
            target.host, target.port, timeout=timeout, context=ssl.create_default_context()
        )
        self._address = target.address

    def connect(self):
        sock = socket.create_connection((self._address, self.port), self.timeout)
        self.sock = self._context.wrap_socket(sock, server_hostname=self.host)


class _PinnedHTTP(http.client.HTTPConnection):
    def __init__(self, target: Target, timeout: float):
        super().__init__(target.host, target.port, timeout=timeout)
        self._address = target.address

    def connect(self):
        self.sock = socket.create_connection((self._address, self.port), self.timeout)


@dataclass(frozen=True)
class Answer:
    status: int | None
    error: str
    duration_s: float


def post(target: Target, body: bytes, headers: dict[str, str], *, timeout: float) -> Answer:
    """POST ``body`` to ``target``: the status (None when no answer came) and what went wrong
    (a timeout, a refused connection, a status of 300 or more)."""
    cls = _PinnedHTTPS if target.scheme == "https" else _PinnedHTTP
    conn = cls(target, timeout)
    start = time.monotonic()
    try:
        conn.request("POST", target.path, body=body, headers=headers)
        response = conn.getresponse()
        response.read(64 * 1024)
        status = response.status
        error = "" if status < 300 else f"the endpoint answered {status} {response.reason}"
        return Answer(status, error, time.monotonic() - start)
    except TimeoutError:
        return Answer(None, f"no answer within {timeout:g} s", time.monotonic() - start)
    except (OSError, http.client.HTTPException) as exc:
        return Answer(None, f"{type(exc).__name__}: {exc}", time.monotonic() - start)
    finally:
        conn.close()
