"""``python manage.py serve``: bootstrap, a Celery worker process and the web server, together.

The worker runs on the Redis the settings name: REDIS_URL, else the embedded one that this
command starts on a unix socket under VAR_DIR (webapp.broker) and stops with the server.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

from django.conf import settings
from django.core.management import call_command
from django.core.management.base import BaseCommand
from django.core.servers import basehttp

from webapp import broker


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
        redis = broker.start(settings.VAR_DIR) if settings.EMBEDDED_REDIS else None
        call_command("bootstrap", url=f"http://{host or '127.0.0.1'}:{port}/")
        workers = [] if no_worker else start_workers(concurrency)

        def stop(signum, frame):
            raise SystemExit(0)

        # SIGTERM stops the server like Ctrl-C does, so the worker is stopped below.
        signal.signal(signal.SIGTERM, stop)
        answer_without_delay()
        try:
            call_command("runserver", addrport, use_reloader=False, use_threading=True)
        finally:
            for worker in workers:
                if worker.poll() is None:
                    worker.send_signal(signal.SIGTERM)  # warm shutdown: tasks in hand finish
            for worker in workers:
                try:
                    worker.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    worker.kill()
                    worker.wait(timeout=10)
            broker.stop(redis)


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


def start_workers(concurrency: int | None = None) -> list[subprocess.Popen]:
    """One worker on the task queue, one on the live-session queue, and Celery beat."""
    env = dict(os.environ, DJANGO_SETTINGS_MODULE="webapp.settings")
    commands = [
        worker_command(concurrency, name="tasks@%h"),
        worker_command(LIVE_CONCURRENCY, queue=settings.LIVE_QUEUE, name="live@%h"),
        beat_command(),
    ]
    procs = [subprocess.Popen(cmd, cwd=settings.BASE_DIR, env=env) for cmd in commands]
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
