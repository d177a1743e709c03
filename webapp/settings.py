"""Django settings of the Loopcheck web app, read from environment variables.

Embedded defaults (no variable set): SQLite under ``var/`` and a Redis that ``manage.py serve``
starts itself on a unix socket under ``var/redis``, so one command runs the whole product with
no server installed; the secret key is generated once and kept in ``var/secret-key`` (readable
by the owner only).
Production: ``DATABASE_URL`` (PostgreSQL, via dj-database-url), ``REDIS_URL`` (broker, result
backend and the cache that the login throttle counts in) and ``LOOPCHECK_HTTPS=1`` behind a
TLS-terminating proxy, which needs ``LOOPCHECK_SECRET_KEY``.

Variables (read here only, typed by webapp.env: a value not of its type stops the process
with ImproperlyConfigured naming the variable; switch: 1/true/yes/on or 0/false/no/off;
number: finite, > 0; unset or blank: the default). The engine's own (LOOPCHECK_CACHE_DIR, its
limits and the sandbox's) are read by assessment.environment; docs/architecture.md has both.

    variable                           type     default                what it does
    LOOPCHECK_HTTPS                    switch   off                    HTTPS only: secure cookies,
                                                                       HSTS, http -> https, the
                                                                       proxy's header trusted;
                                                                       needs LOOPCHECK_SECRET_KEY
    LOOPCHECK_SECRET_KEY               text     var/secret-key         >= 50 random characters,
                                                                       the same for web, workers
    LOOPCHECK_PROXY_SSL_HEADER         text     X-Forwarded-Proto      with HTTPS: the proxy's
                                                                       protocol header ("" when
                                                                       gunicorn terminates TLS)
    LOOPCHECK_HSTS_SECONDS             integer  31536000               with HTTPS: HSTS max-age
    LOOPCHECK_HSTS_INCLUDE_SUBDOMAINS  switch   on                     with HTTPS
    LOOPCHECK_HSTS_PRELOAD             switch   on                     with HTTPS
    LOOPCHECK_CSRF_TRUSTED_ORIGINS     list     none                   comma-separated origins
    LOOPCHECK_LOGIN_RATE               rate     10/min                 login attempts (page and
                                                                       POST /api/token/) per
                                                                       client address, e.g. 100/hour
    LOOPCHECK_NUM_PROXIES              integer  1 with HTTPS, else 0   proxies appending to
                                                                       X-Forwarded-For
    LOOPCHECK_DEBUG                    switch   off                    Django's debug mode
    LOOPCHECK_ALLOWED_HOSTS            list     localhost names        host names served
    LOOPCHECK_VAR_DIR                  path     var/                   SQLite, uploads, broker
    LOOPCHECK_TIME_ZONE                text     UTC                    Django's time zone
    LOOPCHECK_MAX_UPLOAD_MB            number   200                    largest FMU upload
    LOOPCHECK_MAX_SERIES_MB            number   20 (engine caps: 50)   largest series or trend upload
    LOOPCHECK_QUEUE                    text     loopcheck              Celery queue
    LOOPCHECK_LIVE_QUEUE               text     <QUEUE>-live           queue of live sessions
    LOOPCHECK_VISIBILITY_TIMEOUT       number   3600                   s until Redis redelivers
                                                                       an unacknowledged task
    LOOPCHECK_RESTORE_INTERVAL         number   10                     s between scans for them
    LOOPCHECK_MAX_TASKS_PER_CHILD      integer  200                    worker process recycling
    LOOPCHECK_LOG_LEVEL                text     INFO                   the app's log lines
    LOOPCHECK_LEASE_S                  number   45                     s: a silent lease is lost
    LOOPCHECK_SWEEP_S                  number   15                     s between watchdog sweeps
    LOOPCHECK_LOOPS_CHECK_S            number   600                    s between the loops' checks
    LOOPCHECK_BATCH_TIME_LIMIT_S       number   21600                  batch task's soft limit (s)
    LOOPCHECK_LIVE_CONCURRENCY         integer  4                      serve's live workers
    LOOPCHECK_SUMMARY_HELPERS          integer  4                      helper tasks a summary batch
    LOOPCHECK_ADDRPORT                 text     127.0.0.1:8000         where serve listens
    LOOPCHECK_ADMIN_USER               text     engineer               bootstrap's first user
    LOOPCHECK_ADMIN_PASSWORD           text     generated              its first password
    LOOPCHECK_SITE                     text     Demo building          bootstrap's first site
    LOOPCHECK_URL                      text     http://127.0.0.1:8000/ the address it prints
    LOOPCHECK_PLOTLY_FULL              switch   off                    full plotly.js on pages
    LOOPCHECK_WEBHOOK_SCAN_S           number   15                     s between webhook event scans
    LOOPCHECK_WEBHOOK_TIMEOUT_S        number   10                     s a delivery waits for an answer
    LOOPCHECK_WEBHOOK_RETRIES          integer  6                      retries of a failed delivery
    LOOPCHECK_WEBHOOK_BACKOFF_S        number   30                     s before the first retry (doubles)
    LOOPCHECK_WEBHOOK_DISABLE_AFTER    integer  5                      deliveries failed in a row that
                                                                       disable an endpoint
    LOOPCHECK_WEBHOOK_ALLOWED_NETWORKS list     none                   CIDRs of loopback/private
                                                                       addresses webhooks may reach
    DATABASE_URL                       url      SQLite in var/         e.g. postgres://user@host/db
    REDIS_URL                          url      embedded Redis         broker, results, cache
    LOOPCHECK_REDIS_PREFIX             str      loopcheck              first part of every key the
                                                                       app keeps in Redis (live
                                                                       sessions, claims, fan-out,
                                                                       cache): deployments sharing
                                                                       one Redis database each
                                                                       need their own

Errors (every 500, with its traceback) and the app's log lines go to stderr, where gunicorn
and systemd keep them.
"""

from __future__ import annotations

import ipaddress
import os
import re
import secrets
import string
import tempfile
from pathlib import Path

import dj_database_url
import plotly
from django.core.exceptions import ImproperlyConfigured

from webapp.env import env_bool, env_float, env_int, env_list, env_str

BASE_DIR = Path(__file__).resolve().parent.parent
VAR_DIR = Path(env_str("LOOPCHECK_VAR_DIR") or BASE_DIR / "var").resolve()
VAR_DIR.mkdir(parents=True, exist_ok=True)


def _kept_secret_key(path: Path) -> str:
    """The key in ``path``, made once (50 random characters, mode 0600) when there is none.

    Processes that start together (web server and worker) agree: the key is written to a
    temporary file that is then linked into place, which fails when another was first.
    """
    try:
        key = path.read_text().strip()
    except FileNotFoundError:
        key = None
    if key == "":
        raise ImproperlyConfigured(
            f"{path} is empty: delete it (a new key is made) or set LOOPCHECK_SECRET_KEY"
        )
    if key:
        if path.stat().st_mode & 0o077:
            path.chmod(0o600)
        return key
    alphabet = string.ascii_letters + string.digits + "!@#%^&*(-_=+)"
    key = "".join(secrets.choice(alphabet) for _ in range(50))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".secret-key-")  # mode 0600
    try:
        with os.fdopen(fd, "w") as out:
            out.write(key + "\n")
        os.link(tmp, path)
    except FileExistsError:
        return path.read_text().strip()
    finally:
        os.unlink(tmp)
    return key


HTTPS = env_bool("LOOPCHECK_HTTPS")
SECRET_KEY = env_str("LOOPCHECK_SECRET_KEY")
if not SECRET_KEY and HTTPS:
    raise ImproperlyConfigured(
        "LOOPCHECK_HTTPS=1 needs LOOPCHECK_SECRET_KEY: set it to at least 50 random characters, "
        "the same for the web server and every worker, e.g. the output of "
        "python -c 'import secrets; print(secrets.token_urlsafe(50))'"
    )
if SECRET_KEY and HTTPS and len(SECRET_KEY) < 50:
    raise ImproperlyConfigured(
        f"LOOPCHECK_SECRET_KEY has {len(SECRET_KEY)} characters; LOOPCHECK_HTTPS=1 needs at least "
        "50 random characters, e.g. the output of "
        "python -c 'import secrets; print(secrets.token_urlsafe(50))'"
    )
if not SECRET_KEY:
    SECRET_KEY = _kept_secret_key(VAR_DIR / "secret-key")
DEBUG = env_bool("LOOPCHECK_DEBUG")
ALLOWED_HOSTS = env_list("LOOPCHECK_ALLOWED_HOSTS", "localhost,127.0.0.1,[::1],testserver")

INSTALLED_APPS = [
    "django.contrib.admin",
    "django.contrib.auth",
    "django.contrib.contenttypes",
    "django.contrib.sessions",
    "django.contrib.messages",
    "whitenoise.runserver_nostatic",
    "django.contrib.staticfiles",
    "django.forms",
    "rest_framework",
    "rest_framework.authtoken",
    "drf_spectacular",
    "drf_spectacular_sidecar",
    "webapp.sites",
    "webapp.assessments",
    "webapp.live",
    "webapp.api",
    "webapp.measured",
    "webapp.loops",
    "webapp.protocols",
    "webapp.integration",
]

MIDDLEWARE = [
    "django.middleware.security.SecurityMiddleware",
    "whitenoise.middleware.WhiteNoiseMiddleware",
    "django.contrib.sessions.middleware.SessionMiddleware",
    "django.middleware.common.CommonMiddleware",
    "django.middleware.csrf.CsrfViewMiddleware",
    "django.contrib.auth.middleware.AuthenticationMiddleware",
    "django.contrib.messages.middleware.MessageMiddleware",
    "django.middleware.clickjacking.XFrameOptionsMiddleware",
    "webapp.sites.passwords.first_password",
    "webapp.api.versions.deprecation_headers",  # Deprecation and Link on /api/ (not /api/v1/)
]

ROOT_URLCONF = "webapp.urls"
WSGI_APPLICATION = "webapp.wsgi.application"

TEMPLATES = [
    {
        "BACKEND": "django.template.backends.django.DjangoTemplates",
        "DIRS": [BASE_DIR / "templates"],
        "APP_DIRS": True,
        "OPTIONS": {
            "context_processors": [
                "django.template.context_processors.request",
                "django.contrib.auth.context_processors.auth",
                "django.contrib.messages.context_processors.messages",
            ],
        },
    }
]

# Widget templates (templates/widgets/) are looked up like page templates.
FORM_RENDERER = "django.forms.renderers.TemplatesSetting"

# SQLite: WAL and a busy timeout, because web and worker processes write at the same time.
_SQLITE_OPTIONS = {
    "timeout": 30,
    "transaction_mode": "IMMEDIATE",
    "init_command": "PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;",
}
DATABASES = {
    "default": dj_database_url.config(
        default=f"sqlite:///{VAR_DIR / 'loopcheck.sqlite3'}", conn_max_age=60
    )
}
if DATABASES["default"]["ENGINE"] == "django.db.backends.sqlite3":
    DATABASES["default"]["CONN_MAX_AGE"] = 0
    DATABASES["default"].setdefault("OPTIONS", {}).update(_SQLITE_OPTIONS)
DEFAULT_AUTO_FIELD = "django.db.models.BigAutoField"

AUTH_PASSWORD_VALIDATORS = [
    {"NAME": "django.contrib.auth.password_validation.MinimumLengthValidator"},
]
LOGIN_URL = "login"
LOGIN_REDIRECT_URL = "dashboard"
LOGOUT_REDIRECT_URL = "login"

LANGUAGE_CODE = "en"
TIME_ZONE = env_str("LOOPCHECK_TIME_ZONE") or "UTC"
USE_I18N = False
USE_TZ = True

# Static files: whitenoise serves them from the finders, so no collectstatic step is needed;
# plotly.js comes from the installed plotly package (no CDN).
STATIC_URL = "/static/"
STATIC_ROOT = VAR_DIR / "static"
STATIC_ROOT.mkdir(exist_ok=True)
# The partial plotly.js that `make plotly` builds for the pages and report.html (none without
# npm: the pages then load the full plotly.js of the plotly package).
PLOTLY_BUILD_DIR = BASE_DIR / "assessment" / "report" / "build"
STATICFILES_DIRS = [
    *([("build", PLOTLY_BUILD_DIR)] if PLOTLY_BUILD_DIR.is_dir() else []),
    BASE_DIR / "webapp" / "static",
    ("plotly", Path(plotly.__file__).parent / "package_data"),
]
WHITENOISE_USE_FINDERS = True
# Built files are linked with their content hash (?v=...): browsers may keep them for good.
WHITENOISE_IMMUTABLE_FILE_TEST = r"^/static/build/"
WHITENOISE_AUTOREFRESH = DEBUG

MEDIA_ROOT = VAR_DIR / "media"
MAX_UPLOAD_BYTES = int(env_float("LOOPCHECK_MAX_UPLOAD_MB", 200) * 1024 * 1024)
# A measured series is read whole by each worker; the engine's bound (50 MB) caps this one.
MAX_SERIES_BYTES = int(env_float("LOOPCHECK_MAX_SERIES_MB", 20) * 1024 * 1024)
DATA_UPLOAD_MAX_MEMORY_SIZE = 10 * 1024 * 1024
FILE_UPLOAD_MAX_MEMORY_SIZE = 5 * 1024 * 1024

SESSION_COOKIE_HTTPONLY = True
X_FRAME_OPTIONS = "DENY"
CSRF_TRUSTED_ORIGINS = env_list("LOOPCHECK_CSRF_TRUSTED_ORIGINS")
if HTTPS:
    SESSION_COOKIE_SECURE = True
    CSRF_COOKIE_SECURE = True
    SECURE_SSL_REDIRECT = True
    SECURE_HSTS_SECONDS = env_int("LOOPCHECK_HSTS_SECONDS", 31536000)
    SECURE_HSTS_INCLUDE_SUBDOMAINS = env_bool("LOOPCHECK_HSTS_INCLUDE_SUBDOMAINS", True)
    SECURE_HSTS_PRELOAD = env_bool("LOOPCHECK_HSTS_PRELOAD", True)
    _proxy_header = env_str("LOOPCHECK_PROXY_SSL_HEADER", "X-Forwarded-Proto")
    if _proxy_header:
        # Trusted only because the proxy in front sets it on every request it forwards.
        SECURE_PROXY_SSL_HEADER = ("HTTP_" + _proxy_header.upper().replace("-", "_"), "https")

# Login attempts, on the page and at POST /api/token/, per client address (webapp.api.throttle).
LOGIN_RATE = env_str("LOOPCHECK_LOGIN_RATE", "10/min")
if not re.fullmatch(r"\d+/(s|sec|m|min|h|hour|d|day)", LOGIN_RATE):
    raise ImproperlyConfigured(
        f"LOOPCHECK_LOGIN_RATE={LOGIN_RATE!r} is no rate: give attempts/period, e.g. 10/min"
    )
# The client address is the one the proxy in front appends to X-Forwarded-For (with
# LOOPCHECK_HTTPS), else the connection's: a client cannot pick its own by sending the header.
NUM_PROXIES = env_int("LOOPCHECK_NUM_PROXIES", 1 if HTTPS else 0)

# --------------------------------------------------------------------------- REST API
REST_FRAMEWORK = {
    "DEFAULT_AUTHENTICATION_CLASSES": [
        "rest_framework.authentication.TokenAuthentication",
        "rest_framework.authentication.SessionAuthentication",
    ],
    "DEFAULT_PERMISSION_CLASSES": ["rest_framework.permissions.IsAuthenticated"],
    "DEFAULT_PAGINATION_CLASS": "webapp.api.pagination.Pagination",
    "PAGE_SIZE": 50,
    "DEFAULT_SCHEMA_CLASS": "drf_spectacular.openapi.AutoSchema",
    "DEFAULT_RENDERER_CLASSES": [
        "rest_framework.renderers.JSONRenderer",
        "rest_framework.renderers.BrowsableAPIRenderer",
        "webapp.api.renderers.CsvRenderer",  # ?format=csv on every list endpoint
    ],
    "DEFAULT_THROTTLE_RATES": {"login": LOGIN_RATE},
    "NUM_PROXIES": NUM_PROXIES,
    # Size and depth limits before parsing; NaN and Infinity refused (webapp.api.parsers).
    "DEFAULT_PARSER_CLASSES": [
        "webapp.api.parsers.GuardedJSONParser",
        "rest_framework.parsers.FormParser",
        "rest_framework.parsers.MultiPartParser",
    ],
    "EXCEPTION_HANDLER": "webapp.api.parsers.exception_handler",
}
SPECTACULAR_SETTINGS = {
    "TITLE": "Loopcheck API",
    "DESCRIPTION": (
        "Simulation-based assessment of PID loops: create, start and cancel assessments, "
        "upload system models (FMUs), read status, results, KPIs and time series. "
        "Authenticate with 'Authorization: Token <key>' (POST /api/token/ to get one)."
    ),
    "VERSION": "1",
    "SERVE_INCLUDE_SCHEMA": False,
    "SWAGGER_UI_DIST": "SIDECAR",
    "SWAGGER_UI_FAVICON_HREF": "SIDECAR",
    "REDOC_DIST": "SIDECAR",
    "COMPONENT_SPLIT_REQUEST": True,
    "DEFAULT_GENERATOR_CLASS": "webapp.api.versions.VersionedSchemaGenerator",
    # One name for each choice set that several fields share.
    "ENUM_NAME_OVERRIDES": {
        "WebhookEventEnum": "webapp.integration.models.Event.choices",
        "DeliveryStatusEnum": "webapp.integration.models.DeliveryStatus.choices",
        "AssessmentStatusEnum": "webapp.assessments.models.Status.choices",
    },
    "POSTPROCESSING_HOOKS": [
        "drf_spectacular.hooks.postprocess_schema_enums",
        "webapp.api.versions.mark_deprecated",
    ],
}

# --------------------------------------------------------------------------- Celery
from webapp import broker as _broker  # noqa: E402 - the embedded Redis's addresses
from webapp import transport as _transport  # noqa: E402 - registers the broker transport

REDIS_URL = env_str("REDIS_URL")
# Without REDIS_URL, `manage.py serve` starts a Redis of its own on a unix socket under
# VAR_DIR (webapp.broker): one broker path for tasks and live channels in every mode.
EMBEDDED_REDIS = not REDIS_URL
# Keys hold the ids of database rows (a live session's, a run's): two deployments with a
# database each that share one Redis database would read each other's keys under one prefix.
REDIS_KEY_PREFIX = env_str("LOOPCHECK_REDIS_PREFIX") or "loopcheck"
if EMBEDDED_REDIS:
    REDIS_URL = _broker.url(VAR_DIR)
CELERY_RESULT_BACKEND = _broker.for_celery(REDIS_URL)
# Workers take a task and record it as unacknowledged in one step (webapp.transport), so a
# killed worker loses none: the transport by name for redis:// URLs, by the URL's scheme for
# the embedded server's socket (a rediss:// URL keeps kombu's transport).
CELERY_BROKER_URL = _transport.url(REDIS_URL)
CELERY_BROKER_TRANSPORT = _transport.selected_for(REDIS_URL)
CELERY_BROKER_TRANSPORT_OPTIONS = {
    # A queue is one Redis list (no priority lists beside it), which the transport needs to
    # take a task atomically; no task here is sent with a priority.
    "priority_steps": [0],
    # Redis hands an unacknowledged task out again after this many seconds. It must exceed
    # the longest batch task, or a task still running is delivered twice; so it is long,
    # and it is only the backstop. A killed worker's task is sent again by the watchdog
    # (webapp.assessments.watchdog) once its lease is silent for LOOPCHECK_LEASE_S (45 s,
    # swept every 15 s): the loss is the scenario in flight plus at most a minute. A late
    # redelivery of a task that runs elsewhere finds its lease alive and does nothing.
    "visibility_timeout": env_float("LOOPCHECK_VISIBILITY_TIMEOUT", 3600),
    # How often a worker looks for such tasks (s); kombu scans every interval * throttle.
    "unacked_restore_interval": env_float("LOOPCHECK_RESTORE_INTERVAL", 10),
    "unacked_restore_throttle": 1,
}
CELERY_TASK_DEFAULT_QUEUE = env_str("LOOPCHECK_QUEUE") or "loopcheck"
# Live sessions wait on a controller step by step and hold their worker process while they
# run: their own queue, consumed by their own worker, so a session never waits behind an
# assessment's scenarios and an assessment never waits behind sessions.
LIVE_QUEUE = env_str("LOOPCHECK_LIVE_QUEUE") or f"{CELERY_TASK_DEFAULT_QUEUE}-live"
CELERY_TASK_ROUTES = ["webapp.live.routes.route"]  # live sessions and their plans
# A task is acknowledged when it has run, not when a worker takes it: the task of a worker that
# dies mid-batch stays in Redis to be delivered again. Every task may run twice: it checks the
# run token and skips the scenarios stored already.
CELERY_TASK_ACKS_LATE = True
# Late acknowledgement alone still acknowledges the task of a worker process that was killed
# (SIGKILL, out of memory); rejecting it instead puts it back on the queue for another process.
CELERY_TASK_REJECT_ON_WORKER_LOST = True
# A worker process reserves only the task it runs: a batch takes minutes, so a second batch
# reserved behind it would wait while another process is idle, and be lost with it.
CELERY_WORKER_PREFETCH_MULTIPLIER = 1
# A worker process is replaced after this many tasks: the FMU binaries it loads stay mapped
# for the life of the process and whatever they leak is given back when it ends.
CELERY_WORKER_MAX_TASKS_PER_CHILD = env_int("LOOPCHECK_MAX_TASKS_PER_CHILD", 200, minimum=1)
CELERY_WORKER_POOL = "prefork"
CELERY_TASK_SERIALIZER = "json"
CELERY_RESULT_SERIALIZER = "json"
CELERY_ACCEPT_CONTENT = ["json"]
CELERY_RESULT_EXPIRES = 3600
CELERY_RESULT_CHORD_RETRY_INTERVAL = 0.2
CELERY_BROKER_CONNECTION_RETRY_ON_STARTUP = True
CELERY_WORKER_HIJACK_ROOT_LOGGER = False
# Celery beat (started by `manage.py serve`) sends the loops' check (every 10 minutes): it starts
# the re-assessments that are due (webapp.loops.schedule) and stores what changed.
CELERY_BEAT_SCHEDULE = {
    "loops-check": {
        "task": "webapp.loops.tasks.check_loops",
        "schedule": env_float("LOOPCHECK_LOOPS_CHECK_S", 600),
    },
    # The events of the sites' webhook endpoints (webapp.integration.events).
    "webhooks-scan": {
        "task": "webapp.integration.tasks.scan_webhook_events",
        "schedule": env_float("LOOPCHECK_WEBHOOK_SCAN_S", 15),
    },
}

# Throttle counts: in Redis when there is one, so that every web process counts together.
if REDIS_URL:
    CACHES = {
        "default": {
            "BACKEND": "django.core.cache.backends.redis.RedisCache",
            "LOCATION": REDIS_URL,
            "KEY_PREFIX": REDIS_KEY_PREFIX,
        }
    }

LOG_LEVEL = env_str("LOOPCHECK_LOG_LEVEL") or "INFO"
LOGGING = {
    "version": 1,
    "disable_existing_loggers": False,
    "formatters": {"plain": {"format": "%(asctime)s %(levelname)s %(name)s: %(message)s"}},
    "handlers": {
        "console": {"class": "logging.StreamHandler", "stream": "ext://sys.stderr"},
        "errors": {
            "class": "logging.StreamHandler",
            "stream": "ext://sys.stderr",
            "formatter": "plain",
        },
    },
    "loggers": {
        "webapp": {"handlers": ["console"], "level": LOG_LEVEL},
        # Every 500 (ERROR, with the traceback) and refused hosts or requests (security).
        "django.request": {"handlers": ["errors"], "level": "ERROR", "propagate": False},
        "django.security": {"handlers": ["errors"], "level": "WARNING", "propagate": False},
    },
}

# --------------------------------------------------------------------------- the app's own
# Watchdog (webapp.assessments.watchdog): a lease silent this long (s) belongs to a lost task;
# each worker sweeps this often (s).
LEASE_S = env_float("LOOPCHECK_LEASE_S", 45)
SWEEP_S = env_float("LOOPCHECK_SWEEP_S", 15)
# Backstop soft time limit of a batch task (s; the hard limit is a minute later).
BATCH_TIME_LIMIT_S = env_float("LOOPCHECK_BATCH_TIME_LIMIT_S", 6 * 3600)
# Time limit of the replay of a measured step in a worker (s); its sandbox ends a hang sooner.
REPLAY_TIME_LIMIT_S = env_float("LOOPCHECK_REPLAY_TIME_LIMIT_S", 300)
# Worker processes of `manage.py serve` for live sessions.
LIVE_CONCURRENCY = env_int("LOOPCHECK_LIVE_CONCURRENCY", 4, minimum=1)
# The summary's batches are shared with up to this many helper tasks (webapp.assessments.fanout);
# 0 keeps the whole summary in its own task.
SUMMARY_HELPERS = env_int("LOOPCHECK_SUMMARY_HELPERS", 4, minimum=0)
# `manage.py serve`'s address and `manage.py bootstrap`'s first user, site and URL.
ADDRPORT = env_str("LOOPCHECK_ADDRPORT") or "127.0.0.1:8000"
ADMIN_USER = env_str("LOOPCHECK_ADMIN_USER") or "engineer"
ADMIN_PASSWORD = env_str("LOOPCHECK_ADMIN_PASSWORD")
BOOTSTRAP_SITE = env_str("LOOPCHECK_SITE") or "Demo building"
SITE_URL = env_str("LOOPCHECK_URL") or "http://127.0.0.1:8000/"
# The pages load the full plotly.js instead of the partial bundle (the benchmark compares).
FULL_PLOTLY = env_bool("LOOPCHECK_PLOTLY_FULL")
# Webhooks (webapp.integration): the answer awaited (s), the retries of a delivery and the
# first one's delay (s, doubling), the deliveries failed in a row that disable an endpoint,
# and the networks (CIDR) of loopback or private addresses they may go to all the same.
WEBHOOK_TIMEOUT_S = env_float("LOOPCHECK_WEBHOOK_TIMEOUT_S", 10)
WEBHOOK_RETRIES = env_int("LOOPCHECK_WEBHOOK_RETRIES", 6)
WEBHOOK_BACKOFF_S = env_float("LOOPCHECK_WEBHOOK_BACKOFF_S", 30)
WEBHOOK_DISABLE_AFTER = env_int("LOOPCHECK_WEBHOOK_DISABLE_AFTER", 5, minimum=1)
WEBHOOK_ALLOWED_NETWORKS = env_list("LOOPCHECK_WEBHOOK_ALLOWED_NETWORKS")
for _net in WEBHOOK_ALLOWED_NETWORKS:
    try:
        ipaddress.ip_network(_net, strict=False)
    except ValueError:
        raise ImproperlyConfigured(
            f"LOOPCHECK_WEBHOOK_ALLOWED_NETWORKS: {_net!r} is not a network (e.g. 127.0.0.1/32)"
        ) from None
