"""Test set-up shared by tests/webapp and tests/e2e: settings, users and sites, worker processes.

The web tests run against the real services: Redis (REDIS_URL, default redis://127.0.0.1:6379/15)
on a queue of their own, and the database of DATABASE_URL (SQLite in a temporary folder when
unset; PostgreSQL with e.g. DATABASE_URL=postgres://postgres@127.0.0.1:5432/test). The test
database is a file or a server database, so worker processes started by the tests see it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
import uuid
from pathlib import Path

import pytest
from kombu import pools

from tests.assessment.configs import fopdt_config  # noqa: F401 - used by the web tests
from tests.testenv import QUEUE, REDIS_URL, RUN_ID, TMP  # noqa: F401 - the run's own names

ROOT = Path(__file__).resolve().parents[2]


def configure() -> None:
    """Point Django and Celery at the test services (the environment is set by tests.testenv)."""
    import django
    from django.apps import apps

    if not apps.ready:
        django.setup()
    reconfigure(
        broker_url=REDIS_URL,
        result_backend=REDIS_URL,
        task_default_queue=QUEUE,
        task_routes=["webapp.live.routes.route"],
        broker_transport_options={"visibility_timeout": 30.0},
    )


def reconfigure(**conf) -> None:
    """Change the broker or backend settings of this process's Celery app while it runs.

    Celery caches its connection pool and result backend on first use; this drops both so the
    next task sent uses ``conf`` (keys as in Celery's lower-case settings, e.g. broker_url).
    It touches private attributes of the app, which the tests alone need.
    """
    from webapp.celery import app  # once Django is set up by configure()

    app.conf.update(**conf)
    if app._pool is not None:
        app._pool.force_close_all()
        app._pool = None
    app.__dict__.pop("amqp", None)  # its queues and producer pool follow the new settings
    pools.reset()  # kombu's process-wide producer pools hold the connection pools closed above
    app._backend_cache = None
    app._local = threading.local()


configure()


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="session")
def django_db_modify_db_settings(django_db_modify_db_settings_parallel_suffix):
    """A test database that other processes can open: a file for SQLite, a unique name for PG."""
    from django.conf import settings

    db = settings.DATABASES["default"]
    # No persistent connections: the live server's request threads would keep the test
    # database open and PostgreSQL would refuse to drop it.
    db["CONN_MAX_AGE"] = 0
    test = db.setdefault("TEST", {})
    if db["ENGINE"].endswith("sqlite3"):
        test["NAME"] = str(TMP / "test.sqlite3")
    else:
        test["NAME"] = f"test_loopcheck_{RUN_ID}"


@pytest.fixture(autouse=True)
def _media(settings):
    # Fast password hashing: the default hasher costs ~0.5 s per user on this machine.
    settings.PASSWORD_HASHERS = ["django.contrib.auth.hashers.MD5PasswordHasher"]
    settings.MEDIA_ROOT = Path(os.environ["LOOPCHECK_VAR_DIR"]) / "media"
    settings.MEDIA_ROOT.mkdir(parents=True, exist_ok=True)


class People:
    """Two sites and their people: engineer and viewer at A, an outsider who is at B only."""

    def __init__(self):
        from django.contrib.auth import get_user_model

        from webapp.sites.models import Membership, Role, Site

        User = get_user_model()
        self.site_a = Site.objects.create(name="Site A")
        self.site_b = Site.objects.create(name="Site B")
        self.engineer = User.objects.create_user("eng", password="pw-eng-123")
        self.viewer = User.objects.create_user("view", password="pw-view-123")
        self.outsider = User.objects.create_user("out", password="pw-out-123")
        Membership.objects.create(user=self.engineer, site=self.site_a, role=Role.ENGINEER)
        Membership.objects.create(user=self.viewer, site=self.site_a, role=Role.VIEWER)
        Membership.objects.create(user=self.outsider, site=self.site_b, role=Role.ENGINEER)


@pytest.fixture
def people(db):
    return People()


@pytest.fixture
def people_tx(transactional_db):
    return People()


def wait_for(predicate, *, timeout: float, interval: float = 0.1, what: str = "condition"):
    """Poll ``predicate`` until it returns a true value; fail the test after ``timeout`` s."""
    end = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > end:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


# --------------------------------------------------------------------------- workers


def wait_ended(assessment, *, timeout: float):
    """The assessment once it is done or failed (fails the test after ``timeout`` s)."""
    from webapp.assessments.models import Assessment, Status

    return wait_for(
        lambda: Assessment.objects.filter(
            pk=assessment.pk, status__in=[Status.DONE, Status.FAILED, Status.CANCELLED]
        ).first(),
        timeout=timeout,
        interval=0.2,
        what=f"assessment {assessment.pk} to end",
    )


def database_url() -> str:
    """The URL of the database this test process uses (the test database once it exists)."""
    from django.db import connection

    s = connection.settings_dict
    if s["ENGINE"].endswith("sqlite3"):
        return f"sqlite:///{s['NAME']}"
    auth = s.get("USER") or ""
    if s.get("PASSWORD"):
        auth += f":{s['PASSWORD']}"
    return f"postgres://{auth}@{s.get('HOST') or '127.0.0.1'}:{s.get('PORT') or 5432}/{s['NAME']}"


class Worker:
    """A real ``celery -A webapp worker`` process on the test queue and the test database."""

    def __init__(
        self,
        *,
        concurrency: int = 2,
        visibility_timeout: float = 30.0,
        extra_env: dict | None = None,
        cwd: Path | None = None,
        queues: tuple[str, ...] = (QUEUE, f"{QUEUE}-live"),
    ):
        self.cwd = cwd or ROOT
        self.queues = queues
        self.tag = uuid.uuid4().hex[:4]
        self.concurrency = concurrency
        self.visibility_timeout = visibility_timeout
        self.extra_env = extra_env or {}
        self.proc: subprocess.Popen | None = None
        self.log_path = TMP / f"worker-{uuid.uuid4().hex[:6]}.log"
        self.starts = 0

    def env(self) -> dict:
        env = dict(os.environ)
        env.update(
            DJANGO_SETTINGS_MODULE="webapp.settings",
            DATABASE_URL=database_url(),
            REDIS_URL=REDIS_URL,
            LOOPCHECK_QUEUE=QUEUE,
            LOOPCHECK_VISIBILITY_TIMEOUT=str(self.visibility_timeout),
            LOOPCHECK_RESTORE_INTERVAL="1",
            PYTHONWARNINGS="ignore",
            PYTHONPATH=str(ROOT),
            # Django's system checks have their own tests (test_production, test_settings_env);
            # run by Celery in every worker they are half of its start (2.0 of 4.3 s CPU).
            CELERY_SKIP_CHECKS="1",
        )
        env.update(self.extra_env)
        return env

    def start(self, *, timeout: float = 60.0) -> Worker:
        self.starts += 1
        from webapp.assessments.management.commands.serve import worker_command

        # One worker on both queues unless a test gives each queue a worker of its own.
        cmd = worker_command(
            self.concurrency,
            queue=",".join(self.queues),
            name=f"test-{RUN_ID}-{self.tag}-{self.starts}@%h",
            lean=True,
        )
        log = open(self.log_path, "a")  # noqa: SIM115 - the child writes to it for its whole life
        log.write(f"\n==== start {self.starts}\n")
        log.flush()
        self.cwd.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen(
            cmd,
            cwd=self.cwd,
            env=self.env(),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        marker = f"test-{RUN_ID}-{self.tag}-{self.starts}@"

        def ready():
            if self.proc.poll() is not None:
                pytest.fail(f"the worker exited with {self.proc.returncode}:\n{self.log()}")
            text = self.log()
            return marker in text and " ready." in text.split(f"==== start {self.starts}")[-1]

        wait_for(ready, timeout=timeout, what="the worker to be ready")
        return self

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def kill(self) -> None:
        """SIGKILL the worker and its pool processes (its own process group), as a crash would."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        self.proc = None

    def stop(self) -> None:
        """End the worker at the end of a test: its process group at once (SIGKILL, as ``kill``),
        then what it left on the broker (``purge_queue``). A warm shutdown would wait for the
        tasks still in flight (3 to 8 s in the suite's teardowns) and, idle, for the pool's
        processes and threads to notice (2 s); those tasks could also write rows after the test
        that made them has ended, into the database the next test starts from."""
        self.kill()
        purge_queue()


def purge_queue() -> None:
    """Drop what the test queues hold on the broker: their messages (of tests that started
    without a worker), the deliveries routed to them that a killed worker left unacknowledged
    (kombu's ``unacked`` hash, one for every queue of the server, and its index; Redis would
    give them to the next test's worker once the visibility timeout has passed) and the
    inflight lists of their consumers (``webapp.transport``)."""
    import redis
    from kombu.transport.redis import Channel
    from kombu.utils.json import loads

    from webapp import transport

    queues = {QUEUE, f"{QUEUE}-live"}
    client = redis.Redis.from_url(REDIS_URL)
    client.delete(*queues)
    for tag, record in client.hscan_iter(Channel.unacked_key):
        try:
            _, exchange, routing_key = loads(record)
        except (TypeError, ValueError):
            continue
        if routing_key in queues or exchange in queues:
            client.hdel(Channel.unacked_key, tag)
            client.zrem(Channel.unacked_index_key, tag)
    for consumer, queue in client.hgetall(transport.REGISTRY_KEY).items():
        if queue.decode() in queues:
            consumer = consumer.decode()
            client.delete(transport.inflight_key(consumer), transport.heartbeat_key(consumer))
            client.hdel(transport.REGISTRY_KEY, consumer)


# --------------------------------------------------------------------------- stored results

_COMPUTED: dict = {}


def computed_fopdt(n: int = 2) -> dict:
    """plan / run_scenario / summarize of a small FOPDT config, computed once per session."""
    if n not in _COMPUTED:
        from assessment import pipeline

        plan = pipeline.plan(fopdt_config(n))
        scenarios = [pipeline.run_scenario(plan["config"], s) for s in plan["scenarios"]]
        summary = pipeline.summarize(plan["config"], scenarios)
        _COMPUTED[n] = {"plan": plan, "scenarios": scenarios, "summary": summary}
    return _COMPUTED[n]


def make_done_assessment(site, user, *, n: int = 2, name: str = "Done FOPDT"):
    """An assessment in state done with real pipeline results stored as a worker stores them."""
    from django.utils import timezone

    from webapp.assessments import workflow
    from webapp.assessments.models import Assessment, Status

    data = computed_fopdt(n)
    plan = data["plan"]
    a = Assessment.objects.create(
        site=site,
        name=name,
        config=fopdt_config(n, name=name),
        created_by=user,
        status=Status.DONE,
        run_token="t" * 32,
        resolved_config=plan["config"],
        plan=plan["scenarios"],
        parameter_names=plan["parameter_names"],
        n_scenarios=n,
        seed=plan["seed"],
        version=plan["version"],
        fmu_sha256=plan["fmu_sha256"],
        summary=data["summary"],
        started_at=timezone.now(),
        finished_at=timezone.now(),
    )
    for s in data["scenarios"]:
        workflow.store_scenario(a.pk, s, duration_s=0.05)
    return a


def fmu_bytes(model: str = "fopdt") -> bytes:
    from models import fmu_path

    return Path(fmu_path(model)).read_bytes()


def make_system_model(site, user, *, name: str = "Uploaded FOPDT", data: bytes | None = None):
    from django.core.files.uploadedfile import SimpleUploadedFile

    from webapp.assessments.fmus import store_fmu

    upload = SimpleUploadedFile("fopdt.fmu", data if data is not None else fmu_bytes())
    return store_fmu(site, name, upload, user)
