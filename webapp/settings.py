"""Django settings of the Loopcheck web app, read from environment variables.

Embedded defaults (no variable set): SQLite under ``var/`` and Celery on kombu's filesystem
transport under ``var/broker``, so one command runs the whole product with no server.
Production: ``DATABASE_URL`` (PostgreSQL, via dj-database-url) and ``REDIS_URL`` (broker and
result backend).

Variables:
    LOOPCHECK_SECRET_KEY      secret key (a fixed development key when unset)
    LOOPCHECK_DEBUG           "1" for Django's debug mode (default off)
    LOOPCHECK_ALLOWED_HOSTS   comma-separated host names (default localhost names)
    LOOPCHECK_VAR_DIR         folder for the SQLite file, uploads and the embedded broker
    DATABASE_URL              e.g. postgres://user@127.0.0.1:5432/loopcheck
    REDIS_URL                 e.g. redis://127.0.0.1:6379/0
    LOOPCHECK_QUEUE           Celery queue name (default "loopcheck")
    LOOPCHECK_VISIBILITY_TIMEOUT  s after which Redis redelivers an unacknowledged task
    LOOPCHECK_RESTORE_INTERVAL    s between a worker's scans for such tasks (default 10)
    LOOPCHECK_MAX_TASKS_PER_CHILD worker process recycling (default 200)
    LOOPCHECK_MAX_UPLOAD_MB   largest FMU upload (default 200)
"""

from __future__ import annotations

import os
from pathlib import Path

import dj_database_url
import plotly

BASE_DIR = Path(__file__).resolve().parent.parent
VAR_DIR = Path(os.environ.get("LOOPCHECK_VAR_DIR", BASE_DIR / "var")).resolve()
VAR_DIR.mkdir(parents=True, exist_ok=True)


def _flag(name: str, default: bool = False) -> bool:
    value = os.environ.get(name)
    if value is None:
        return default
    return value.strip().lower() in ("1", "true", "yes", "on")


SECRET_KEY = os.environ.get(
    "LOOPCHECK_SECRET_KEY", "loopcheck-development-key-change-me-in-production-0123456789"
)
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
DATA_UPLOAD_MAX_MEMORY_SIZE = 10 * 1024 * 1024
FILE_UPLOAD_MAX_MEMORY_SIZE = 5 * 1024 * 1024

SESSION_COOKIE_HTTPONLY = True
X_FRAME_OPTIONS = "DENY"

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
REDIS_URL = os.environ.get("REDIS_URL", "").strip()
BROKER_DIR = VAR_DIR / "broker"
if REDIS_URL:
    CELERY_BROKER_URL = REDIS_URL
    CELERY_RESULT_BACKEND = REDIS_URL
    CELERY_BROKER_TRANSPORT_OPTIONS = {
        # A task whose worker died is delivered again after this many seconds.
        "visibility_timeout": float(os.environ.get("LOOPCHECK_VISIBILITY_TIMEOUT", "900")),
        # How often a worker looks for such tasks (s); kombu scans every interval * throttle.
        "unacked_restore_interval": float(os.environ.get("LOOPCHECK_RESTORE_INTERVAL", "10")),
        "unacked_restore_throttle": 1,
    }
else:
    for _sub in ("queue", "results", "control"):
        (BROKER_DIR / _sub).mkdir(parents=True, exist_ok=True)
    CELERY_BROKER_URL = "filesystem://"
    CELERY_BROKER_TRANSPORT_OPTIONS = {
        "data_folder_in": str(BROKER_DIR / "queue"),
        "data_folder_out": str(BROKER_DIR / "queue"),
        "control_folder": str(BROKER_DIR / "control"),
        "store_processed": False,  # consumed messages are deleted, not kept
        "polling_interval": 0.05,  # ~50 ms round trip instead of ~1 s at the default
    }
    CELERY_RESULT_BACKEND = f"file://{BROKER_DIR / 'results'}"
CELERY_TASK_DEFAULT_QUEUE = os.environ.get("LOOPCHECK_QUEUE", "loopcheck")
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

LOGGING = {
    "version": 1,
    "disable_existing_loggers": False,
    "handlers": {"console": {"class": "logging.StreamHandler"}},
    "loggers": {
        "webapp": {"handlers": ["console"], "level": os.environ.get("LOOPCHECK_LOG_LEVEL", "INFO")},
    },
}
