"""The Celery app of the web layer; its configuration is the CELERY_* part of the settings.

Start a worker with ``celery -A webapp worker`` (prefork pool: fmpy changes the working
directory while loading binaries and FMUs are not thread-safe, so each worker process keeps its
own FMU instance).
"""

from __future__ import annotations

import os
import threading

from celery import Celery
from celery.signals import worker_ready

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "webapp.settings")

app = Celery("webapp")
app.config_from_object("django.conf:settings", namespace="CELERY")
app.autodiscover_tasks(["webapp.assessments", "webapp.live"])


@worker_ready.connect
def _start_watchdog(**_) -> None:
    """Each worker's main process sweeps the leases of running runs (webapp.assessments.watchdog):
    tasks of a lost worker or a lost queue are sent again."""
    from webapp.assessments import watchdog

    watchdog.start_thread()


def reconfigure(**conf) -> None:
    """Change the broker or backend settings of this process at run time.

    Celery caches its connection pool and result backend on first use; this drops both so the
    next task sent uses ``conf`` (keys as in Celery's lower-case settings, e.g. broker_url).
    """
    app.conf.update(**conf)
    if app._pool is not None:
        app._pool.force_close_all()
        app._pool = None
    app.__dict__.pop("amqp", None)  # its queues and producer pool follow the new settings
    from kombu import pools

    pools.reset()  # kombu's process-wide producer pools hold the connection pools closed above
    app._backend_cache = None
    app._local = threading.local()
