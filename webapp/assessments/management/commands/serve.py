"""``python manage.py serve``: bootstrap, a Celery worker process and the web server, together.

The worker runs on the Redis the settings name: REDIS_URL, else the embedded one that this
command starts on a unix socket under VAR_DIR (webapp.broker) and stops with the server.

The command supervises what it started (:class:`Supervisor`): the embedded Redis and each
worker that ends while the server runs (killed, out of memory) is started again at once, and
the log says which, with its exit status and its new process id.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable

from django.conf import settings
from django.core.management import call_command
from django.core.management.base import BaseCommand
from django.core.servers import basehttp

from webapp import broker

log = logging.getLogger("webapp.serve")

#: How often the supervisor looks at its children (s).
WATCH_S = 0.5


class Command(BaseCommand):
    help = "Run the whole product: bootstrap, the Celery workers (tasks, live sessions), the web server."

    def add_arguments(self, parser):
        parser.add_argument("addrport", nargs="?", default=settings.ADDRPORT)
        parser.add_argument(
            "--concurrency", type=int, default=None, help="worker processes (default: cores)"
        )
        parser.add_argument("--no-worker", action="store_true", help="web server only")

    def handle(self, *args, addrport, concurrency, no_worker, **options):
        host, _, port = addrport.rpartition(":")
        supervisor = Supervisor()
        if settings.EMBEDDED_REDIS:
            supervisor.add(
                "the embedded Redis", lambda: broker.start(settings.VAR_DIR), stops_last=True
            )
        call_command("bootstrap", url=f"http://{host or '127.0.0.1'}:{port}/")
        if not no_worker:
            for name, cmd in worker_commands(concurrency):
                supervisor.add(name, lambda cmd=cmd: start_worker(cmd))
        supervisor.start()

        def stop(signum, frame):
            raise SystemExit(0)

        # SIGTERM stops the server like Ctrl-C does, so the worker is stopped below.
        signal.signal(signal.SIGTERM, stop)
        answer_without_delay()
        try:
            call_command("runserver", addrport, use_reloader=False, use_threading=True)
        finally:
            supervisor.stop()


class Supervisor:
    """Children of the command (the embedded Redis, the workers), each started again when it
    ends while the command runs. One thread starts and watches them all: the embedded Redis
    ends with the thread that started it (PR_SET_PDEATHSIG), so that thread lives as long as
    the command."""

    def __init__(self) -> None:
        self.children: list[tuple[str, Callable[[], subprocess.Popen | None]]] = []
        self.procs: dict[str, subprocess.Popen | None] = {}
        self.restarts: dict[str, int] = {}
        self.last: set[str] = set()
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    def add(
        self, name: str, start: Callable[[], subprocess.Popen | None], *, stops_last=False
    ) -> None:
        """Supervise ``name``, started by ``start`` (None: already running elsewhere, e.g. a
        Redis that answers on the socket; then not supervised); ``stops_last``: stopped after
        the others (the broker, after the workers)."""
        self.children.append((name, start))
        if stops_last:
            self.last.add(name)

    def start(self) -> None:
        """Start every child in order, in the supervising thread; returns once they run."""
        self._thread = threading.Thread(target=self._run, name="loopcheck-serve", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            raise self._error

    def _run(self) -> None:
        try:
            for name, start in self.children:
                self.procs[name] = proc = start()
                if proc is not None:
                    log.info("serve: started %s (pid %s)", name, proc.pid)
        except BaseException as exc:  # noqa: BLE001 - raised again in the command's thread
            self._error = exc
            self._ready.set()
            return
        time.sleep(0.5)  # the workers' first imports
        self._ready.set()
        while not self._stop.wait(WATCH_S):
            self.check()

    def check(self) -> None:
        """Start again each child that ended (the first ones first: Redis before workers)."""
        for name, start in self.children:
            proc = self.procs.get(name)
            if proc is None or proc.poll() is None or self._stop.is_set():
                continue
            log.warning(
                "serve: %s (pid %s) ended with status %s; starting it again",
                name,
                proc.pid,
                proc.returncode,
            )
            try:
                self.procs[name] = again = start()
            except Exception:  # noqa: BLE001 - the next check tries again
                log.exception("serve: %s could not be started again", name)
                continue
            self.restarts[name] = self.restarts.get(name, 0) + 1
            log.warning("serve: %s started again (pid %s)", name, again.pid if again else None)

    def stop(self) -> None:
        """Stop watching; the workers get a warm shutdown (tasks in hand finish), then Redis
        stops."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        workers = [p for n, p in self.procs.items() if p is not None and n not in self.last]
        for worker in workers:
            if worker.poll() is None:
                worker.send_signal(signal.SIGTERM)
        for worker in workers:
            try:
                worker.wait(timeout=60)
            except subprocess.TimeoutExpired:
                worker.kill()
                worker.wait(timeout=10)
        for name in self.last:
            broker.stop(self.procs.get(name))


def worker_command(
    concurrency: int | None = None,
    *,
    queue: str | None = None,
    loglevel: str = "INFO",
    name: str | None = None,
    lean: bool | None = None,
) -> list[str]:
    """The command line of a worker for these settings: the default queue unless ``queue``;
    ``lean`` (default: with the embedded Redis, one worker) turns gossip, mingle and heartbeat
    off."""
    cmd = [
        sys.executable,
        "-m",
        "celery",
        "-A",
        "webapp",
        "worker",
        f"--loglevel={loglevel}",
        "-Q",
        queue or settings.CELERY_TASK_DEFAULT_QUEUE,
        "--pool=prefork",
    ]
    if concurrency:
        cmd.append(f"--concurrency={concurrency}")
    if name:
        cmd += ["-n", name]
    if lean if lean is not None else settings.EMBEDDED_REDIS:
        # A single local worker has no peers to gossip or mingle with.
        cmd += ["--without-gossip", "--without-mingle", "--without-heartbeat"]
    return cmd


def beat_command(loglevel: str = "INFO") -> list[str]:
    """Celery beat: the periodic tasks of ``CELERY_BEAT_SCHEDULE`` (the loops' check), its
    schedule state kept under the var folder."""
    state = settings.VAR_DIR / "celerybeat-schedule"
    return [
        sys.executable,
        "-m",
        "celery",
        "-A",
        "webapp",
        "beat",
        f"--loglevel={loglevel}",
        f"--schedule={state}",
    ]


#: Worker processes for live sessions: each holds one while its controller answers.
LIVE_CONCURRENCY = settings.LIVE_CONCURRENCY


def worker_commands(concurrency: int | None = None) -> list[tuple[str, list[str]]]:
    """One worker on the task queue, one on the live-session queue, and Celery beat (the
    loops' periodic check), by name."""
    return [
        ("the task worker", worker_command(concurrency, name="tasks@%h")),
        (
            "the live-session worker",
            worker_command(LIVE_CONCURRENCY, queue=settings.LIVE_QUEUE, name="live@%h"),
        ),
        ("Celery beat", beat_command()),
    ]


def start_worker(cmd: list[str]) -> subprocess.Popen:
    # The command that starts the worker has run Django's system checks (a management
    # command's requires_system_checks); Celery's Django fixup would run them again in each
    # worker, which is half of a worker's start (2.0 of 4.3 s CPU, the URL conf and its views).
    env = dict(os.environ, DJANGO_SETTINGS_MODULE="webapp.settings", CELERY_SKIP_CHECKS="1")
    return subprocess.Popen(cmd, cwd=settings.BASE_DIR, env=env)


def start_workers(concurrency: int | None = None) -> list[subprocess.Popen]:
    """One worker on the task queue and one on the live-session queue (unsupervised)."""
    procs = [start_worker(cmd) for _, cmd in worker_commands(concurrency)]
    time.sleep(0.5)
    return procs


def answer_without_delay() -> None:
    """Set TCP_NODELAY on the development server's connections.

    Its handler writes the headers and the body of a response separately; on a kept-alive
    connection Nagle's algorithm then holds the body until the client's delayed ACK (~40 ms),
    which made every live-session step take that long.
    """
    server = basehttp.WSGIServer
    if getattr(server, "_loopcheck_nodelay", False):
        return
    accept = server.get_request

    def get_request(self):
        conn, address = accept(self)
        try:
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass  # not a TCP socket
        return conn, address

    server.get_request = get_request
    server._loopcheck_nodelay = True
