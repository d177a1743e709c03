"""Django settings of the Loopcheck web app, read from environment variables.

Embedded defaults (no variable set): SQLite under ``var/`` and a Redis that ``manage.py serve``
starts itself on a unix socket under ``var/redis``, so one command runs the whole product with
no server installed; the secret key is generated once and kept in ``var/secret-key`` (readable
by the owner only).
Production: ``DATABASE_URL`` (PostgreSQL, via dj-database-url), ``REDIS_URL`` (broker, result
backend and the cache that the login throttle counts in) and ``LOOPCHECK_HTTPS=1`` behind a
TLS-terminating proxy, which needs ``LOOPCHECK_SECRET_KEY``.

Variables:
    LOOPCHECK_HTTPS           "1": served over HTTPS only: secure session and CSRF cookies,
                              HSTS, redirect of http to https, the proxy's protocol header
                              trusted; refuses to start without LOOPCHECK_SECRET_KEY
    LOOPCHECK_SECRET_KEY      secret key (at least 50 random characters); when unset and
                              LOOPCHECK_HTTPS is off, the key kept in var/secret-key
    LOOPCHECK_PROXY_SSL_HEADER  with LOOPCHECK_HTTPS: the header by which the proxy says a
                              request came over https (default X-Forwarded-Proto; the proxy
                              must set it on every request); "" when gunicorn terminates TLS
    LOOPCHECK_HSTS_SECONDS    with LOOPCHECK_HTTPS: HSTS max-age (default 31536000, a year)
    LOOPCHECK_HSTS_INCLUDE_SUBDOMAINS, LOOPCHECK_HSTS_PRELOAD  "0" to leave out (default on)
    LOOPCHECK_CSRF_TRUSTED_ORIGINS  comma-separated origins, e.g. https://loopcheck.example.org
    LOOPCHECK_LOGIN_RATE      login attempts (page and POST /api/token/) per client address,
                              e.g. 10/min (default), 100/hour
    LOOPCHECK_NUM_PROXIES     proxies in front that append to X-Forwarded-For (default 1 with
                              LOOPCHECK_HTTPS, else 0: the connection's address counts)
    LOOPCHECK_DEBUG           "1" for Django's debug mode (default off)
    LOOPCHECK_ALLOWED_HOSTS   comma-separated host names (default localhost names)
    LOOPCHECK_VAR_DIR         folder for the SQLite file, uploads and the embedded broker
    DATABASE_URL              e.g. postgres://user@127.0.0.1:5432/loopcheck
    REDIS_URL                 e.g. redis://127.0.0.1:6379/0
    LOOPCHECK_QUEUE           Celery queue name (default "loopcheck")
    LOOPCHECK_LIVE_QUEUE      queue of live sessions (default "<LOOPCHECK_QUEUE>-live")
    LOOPCHECK_VISIBILITY_TIMEOUT  s after which Redis redelivers an unacknowledged task
    LOOPCHECK_RESTORE_INTERVAL    s between a worker's scans for such tasks (default 10)
    LOOPCHECK_MAX_TASKS_PER_CHILD worker process recycling (default 200)
    LOOPCHECK_MAX_UPLOAD_MB   largest FMU upload (default 200)
    LOOPCHECK_MAX_SERIES_MB   largest measured series (csv) upload (default 20, at most 50)
    LOOPCHECK_LOG_LEVEL       level of the app's own log lines (default INFO)

Errors (every 500, with its traceback) and the app's log lines go to stderr, where gunicorn
and systemd keep them.
"""

from __future__ import annotations

import os
import re
import secrets
import string
import tempfile
from pathlib import Path

import dj_database_url
import plotly
from django.core.exceptions import ImproperlyConfigured

BASE_DIR = Path(__file__).resolve().parent.parent
VAR_DIR = Path(os.environ.get("LOOPCHECK_VAR_DIR", BASE_DIR / "var")).resolve()
VAR_DIR.mkdir(parents=True, exist_ok=True)


def _flag(name: str, default: bool = False) -> bool:
    value = os.environ.get(name)
    if value is None:
        return default
    return value.strip().lower() in ("1", "true", "yes", "on")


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


HTTPS = _flag("LOOPCHECK_HTTPS")
SECRET_KEY = os.environ.get("LOOPCHECK_SECRET_KEY", "").strip()
if not SECRET_KEY and HTTPS:
    raise ImproperlyConfigured(
        "LOOPCHECK_HTTPS=1 needs LOOPCHECK_SECRET_KEY: set it to at least 50 random characters, "
        "the same for the web server and every worker, e.g. the output of "
        "python -c 'import secrets; print(secrets.token_urlsafe(50))'"
    )
if not SECRET_KEY:
    SECRET_KEY = _kept_secret_key(VAR_DIR / "secret-key")
DEBUG = _flag("LOOPCHECK_DEBUG")
ALLOWED_HOSTS = [
    h.strip()
    for h in os.environ.get(
        "LOOPCHECK_ALLOWED_HOSTS", "localhost,127.0.0.1,[::1],testserver"
    ).split(",")
    if h.strip()
]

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
    "webapp.api",
    "webapp.measured",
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
TIME_ZONE = os.environ.get("LOOPCHECK_TIME_ZONE", "UTC")
USE_I18N = False
USE_TZ = True

# Static files: whitenoise serves them from the finders, so no collectstatic step is needed;
# plotly.js comes from the installed plotly package (no CDN).
STATIC_URL = "/static/"
STATIC_ROOT = VAR_DIR / "static"
STATIC_ROOT.mkdir(exist_ok=True)
STATICFILES_DIRS = [
    BASE_DIR / "webapp" / "static",
    ("plotly", Path(plotly.__file__).parent / "package_data"),
]
WHITENOISE_USE_FINDERS = True
# Built files are linked with their content hash (?v=...): browsers may keep them for good.
WHITENOISE_IMMUTABLE_FILE_TEST = r"^/static/build/"
WHITENOISE_AUTOREFRESH = DEBUG

MEDIA_ROOT = VAR_DIR / "media"
MAX_UPLOAD_BYTES = int(float(os.environ.get("LOOPCHECK_MAX_UPLOAD_MB", "200")) * 1024 * 1024)
# A measured series is read whole by each worker; the engine's bound (50 MB) caps this one.
MAX_SERIES_BYTES = int(float(os.environ.get("LOOPCHECK_MAX_SERIES_MB", "20")) * 1024 * 1024)
DATA_UPLOAD_MAX_MEMORY_SIZE = 10 * 1024 * 1024
FILE_UPLOAD_MAX_MEMORY_SIZE = 5 * 1024 * 1024

SESSION_COOKIE_HTTPONLY = True
X_FRAME_OPTIONS = "DENY"
CSRF_TRUSTED_ORIGINS = [
    o.strip() for o in os.environ.get("LOOPCHECK_CSRF_TRUSTED_ORIGINS", "").split(",") if o.strip()
]
if HTTPS:
    SESSION_COOKIE_SECURE = True
    CSRF_COOKIE_SECURE = True
    SECURE_SSL_REDIRECT = True
    SECURE_HSTS_SECONDS = int(os.environ.get("LOOPCHECK_HSTS_SECONDS", "31536000"))
    SECURE_HSTS_INCLUDE_SUBDOMAINS = _flag("LOOPCHECK_HSTS_INCLUDE_SUBDOMAINS", True)
    SECURE_HSTS_PRELOAD = _flag("LOOPCHECK_HSTS_PRELOAD", True)
    _proxy_header = os.environ.get("LOOPCHECK_PROXY_SSL_HEADER", "X-Forwarded-Proto").strip()
    if _proxy_header:
        # Trusted only because the proxy in front sets it on every request it forwards.
        SECURE_PROXY_SSL_HEADER = ("HTTP_" + _proxy_header.upper().replace("-", "_"), "https")

# Login attempts, on the page and at POST /api/token/, per client address (webapp.api.throttle).
LOGIN_RATE = os.environ.get("LOOPCHECK_LOGIN_RATE", "10/min").strip()
if not re.fullmatch(r"\d+/(s|sec|m|min|h|hour|d|day)", LOGIN_RATE):
    raise ImproperlyConfigured(
        f"LOOPCHECK_LOGIN_RATE={LOGIN_RATE!r} is no rate: give attempts/period, e.g. 10/min"
    )
# The client address is the one the proxy in front appends to X-Forwarded-For (with
# LOOPCHECK_HTTPS), else the connection's: a client cannot pick its own by sending the header.
NUM_PROXIES = int(os.environ.get("LOOPCHECK_NUM_PROXIES", "1" if HTTPS else "0"))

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
}

# --------------------------------------------------------------------------- Celery
from webapp import broker as _broker  # noqa: E402 - the embedded Redis's addresses

REDIS_URL = os.environ.get("REDIS_URL", "").strip()
# Without REDIS_URL, `manage.py serve` starts a Redis of its own on a unix socket under
# VAR_DIR (webapp.broker): one broker path for tasks and live channels in every mode.
EMBEDDED_REDIS = not REDIS_URL
if EMBEDDED_REDIS:
    REDIS_URL = _broker.url(VAR_DIR)
CELERY_BROKER_URL = _broker.for_celery(REDIS_URL)
CELERY_RESULT_BACKEND = CELERY_BROKER_URL
CELERY_BROKER_TRANSPORT_OPTIONS = {
    # Redis hands an unacknowledged task out again after this many seconds. It must exceed
    # the longest batch task, or a task still running is delivered twice; so it is long,
    # and it is only the backstop. A killed worker's task is sent again by the watchdog
    # (webapp.assessments.watchdog) once its lease is silent for LOOPCHECK_LEASE_S (45 s,
    # swept every 15 s): the loss is the scenario in flight plus at most a minute. A late
    # redelivery of a task that runs elsewhere finds its lease alive and does nothing.
    "visibility_timeout": float(os.environ.get("LOOPCHECK_VISIBILITY_TIMEOUT", "3600")),
    # How often a worker looks for such tasks (s); kombu scans every interval * throttle.
    "unacked_restore_interval": float(os.environ.get("LOOPCHECK_RESTORE_INTERVAL", "10")),
    "unacked_restore_throttle": 1,
}
CELERY_TASK_DEFAULT_QUEUE = os.environ.get("LOOPCHECK_QUEUE", "loopcheck")
# Live sessions wait on a controller step by step and hold their worker process while they
# run: their own queue, consumed by their own worker, so a session never waits behind an
# assessment's scenarios and an assessment never waits behind sessions.
LIVE_QUEUE = os.environ.get("LOOPCHECK_LIVE_QUEUE", f"{CELERY_TASK_DEFAULT_QUEUE}-live")
CELERY_TASK_ROUTES = {"webapp.assessments.tasks.run_live_session": {"queue": LIVE_QUEUE}}
CELERY_TASK_ACKS_LATE = True
CELERY_TASK_REJECT_ON_WORKER_LOST = True
CELERY_WORKER_PREFETCH_MULTIPLIER = 1
CELERY_WORKER_MAX_TASKS_PER_CHILD = int(os.environ.get("LOOPCHECK_MAX_TASKS_PER_CHILD", "200"))
CELERY_WORKER_POOL = "prefork"
CELERY_TASK_SERIALIZER = "json"
CELERY_RESULT_SERIALIZER = "json"
CELERY_ACCEPT_CONTENT = ["json"]
CELERY_RESULT_EXPIRES = 3600
CELERY_RESULT_CHORD_RETRY_INTERVAL = 0.2
CELERY_BROKER_CONNECTION_RETRY_ON_STARTUP = True
CELERY_WORKER_HIJACK_ROOT_LOGGER = False

# Throttle counts: in Redis when there is one, so that every web process counts together.
if REDIS_URL:
    CACHES = {
        "default": {
            "BACKEND": "django.core.cache.backends.redis.RedisCache",
            "LOCATION": REDIS_URL,
            "KEY_PREFIX": "loopcheck",
        }
    }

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
        "webapp": {"handlers": ["console"], "level": os.environ.get("LOOPCHECK_LOG_LEVEL", "INFO")},
        # Every 500 (ERROR, with the traceback) and refused hosts or requests (security).
        "django.request": {"handlers": ["errors"], "level": "ERROR", "propagate": False},
        "django.security": {"handlers": ["errors"], "level": "WARNING", "propagate": False},
    },
}
