"""The test run's own names and environment, set when the suite's first conftest loads.

Each pytest process that runs tests (the only one, or each pytest-xdist worker) draws its own
run id: its Celery queue, its temporary folder (the SQLite test database, uploads, the broker's
var/) and its PostgreSQL test database are its own, so workers side by side never take each
other's tasks or rows. Processes started by a test (a Celery worker, ``manage.py serve``)
inherit the environment set here.

pytest-django sets Django up before any conftest is read when ``DJANGO_SETTINGS_MODULE`` is in
the environment, and the settings read the environment once; so an xdist worker must not
inherit this environment from its controller: ``restore`` (called by ``tests/conftest.py``
before the workers start) puts back what was there before.
"""

from __future__ import annotations

import os
import tempfile
import uuid
from pathlib import Path

RUN_ID = uuid.uuid4().hex[:10]
TMP = Path(tempfile.mkdtemp(prefix=f"loopcheck-test-{RUN_ID}-"))
QUEUE = f"loopcheck-test-{RUN_ID}"
REDIS_URL = (
    os.environ.get("LOOPCHECK_TEST_REDIS_URL")
    or os.environ.get("REDIS_URL")
    or "redis://127.0.0.1:6379/15"
)

_SET = {
    "DJANGO_SETTINGS_MODULE": "webapp.settings",
    "LOOPCHECK_VAR_DIR": str(TMP / "var"),
    "REDIS_URL": REDIS_URL,
    "LOOPCHECK_QUEUE": QUEUE,
    # Row ids repeat across the workers' test databases: each keeps its Redis keys apart.
    "LOOPCHECK_REDIS_PREFIX": QUEUE,
    # The suite logs in far more often than a person: the login throttle's own tests set
    # their rate (tests/webapp/test_throttle.py).
    "LOOPCHECK_LOGIN_RATE": "100000/min",
}
_KEPT = {"DJANGO_SETTINGS_MODULE", "LOOPCHECK_VAR_DIR", "LOOPCHECK_LOGIN_RATE"}  # a person's
_BEFORE = {key: os.environ.get(key) for key in _SET}

for key, value in _SET.items():
    if key in _KEPT:
        os.environ.setdefault(key, value)
    else:
        os.environ[key] = value


def restore() -> None:
    """The environment as it was before this module set it (for processes that draw their own)."""
    for key, value in _BEFORE.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
