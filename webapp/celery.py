"""The Celery app of the web layer; its configuration is the CELERY_* part of the settings.

Start a worker with ``celery -A webapp worker`` (prefork pool: fmpy changes the working
directory while loading binaries and FMUs are not thread-safe, so each worker process keeps its
own FMU instance).
"""

from __future__ import annotations

import os

from celery import Celery

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "webapp.settings")

app = Celery("webapp")
app.config_from_object("django.conf:settings", namespace="CELERY")
# Workers import the task modules; the web process sends tasks by name and never imports them
# (they load the engine's FMU layer).
app.autodiscover_tasks(
    ["webapp.assessments", "webapp.live", "webapp.measured", "webapp.loops", "webapp.integration"]
)
