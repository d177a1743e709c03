"""A redis-server of the test's own, on a free port, that the test may stop and restart (never
the shared server)."""

from __future__ import annotations

import contextlib
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import redis
from redis.backoff import NoBackoff
from redis.retry import Retry


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RedisServer:
    """``redis-server`` on 127.0.0.1:``port`` without persistence: a restart loses every
    queued message, as a server restarted without its data does."""

    def __init__(self, folder: Path, port: int | None = None) -> None:
        self.fixed = port is not None
        self.port = port or free_port()
        self.folder = folder
        self.proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self, *, move: bool = True) -> RedisServer:
        """Start the server. With ``move`` and a port of ``free_port``'s, another free port is
        taken when another process bound this one meanwhile (tests run in parallel); a
        restart keeps its port, which the clients know."""
        for _ in range(5):
            if self._started():
                return self
            if self.fixed or not move:
                break
            self.port = free_port()
        raise RuntimeError(f"redis-server did not start on port {self.port}")

    def _started(self) -> bool:
        """True once this server, not another process on its port, answers."""
        binary = shutil.which("redis-server")
        assert binary, "redis-server is not installed"
        self.folder.mkdir(parents=True, exist_ok=True)
        cmd = [binary, "--port", str(self.port), "--bind", "127.0.0.1", "--save", ""]
        cmd += ["--appendonly", "no", "--dir", str(self.folder)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        client = redis.Redis(  # one try a look: a port that is not Redis's answers nothing
            host="127.0.0.1",
            port=self.port,
            socket_connect_timeout=0.2,
            socket_timeout=0.5,
            retry=Retry(NoBackoff(), 0),
        )
        try:
            for _ in range(200):
                if self.proc.poll() is not None:  # it could not bind: the port is another's
                    self.proc = None
                    return False
                try:
                    pid = client.info("server")["process_id"]
                except redis.RedisError:
                    time.sleep(0.05)
                    continue
                if pid == self.proc.pid:
                    return True
                break  # another server answers on the port
        finally:
            client.close()
        self.stop()
        return False

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait(timeout=10)
            self.proc = None

    def restart(self) -> None:
        self.stop()
        self.start(move=False)


@contextlib.contextmanager
def sent_to_own_redis(folder: Path) -> Iterator[RedisServer]:
    """A RedisServer of the caller's own that this process's Celery app sends to meanwhile.

    A kill test needs one: kombu keeps the unacknowledged tasks of every queue in one hash,
    so on the shared server any other test's worker (visibility timeout 30 s) would hand a
    killed worker's tasks out again, and the test would pass without the watchdog."""
    from tests.webapp.harness import reconfigure
    from webapp.celery import app

    server = RedisServer(folder).start()
    before = {k: app.conf[k] for k in ("broker_url", "result_backend")}
    reconfigure(broker_url=server.url, result_backend=server.url)
    try:
        yield server
    finally:
        reconfigure(**before)
        server.stop()
