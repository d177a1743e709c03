"""The production switch LOOPCHECK_HTTPS, the secret key, and 500s in the log.

Settings are read once per process, so each case runs Django in a process of its own with
the environment it names.
"""

from __future__ import annotations

import os
import secrets
import stat
import string
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def django(tmp_path: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    """``python *args`` in the repository with only the variables given (and the var folder)."""
    clean = {
        k: v
        for k, v in os.environ.items()
        # Not what the test process set for itself (e.g. DJANGO_ALLOW_ASYNC_UNSAFE by a
        # browser test), nor this project's settings.
        if not k.startswith(("LOOPCHECK_", "DJANGO_")) and k not in ("DATABASE_URL", "REDIS_URL")
    }
    clean.update(
        DJANGO_SETTINGS_MODULE="webapp.settings",
        LOOPCHECK_VAR_DIR=str(tmp_path / "var"),
        PYTHONWARNINGS="ignore",
        **env,
    )
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=clean, capture_output=True, text=True, timeout=120
    )


def random_key() -> str:
    alphabet = string.ascii_letters + string.digits + string.punctuation.replace("$", "")
    return "".join(secrets.choice(alphabet) for _ in range(50))


def test_https_without_a_secret_key_refuses_to_start(tmp_path):
    run = django(tmp_path, "manage.py", "check", LOOPCHECK_HTTPS="1")
    assert run.returncode != 0
    assert "ImproperlyConfigured: LOOPCHECK_HTTPS=1 needs LOOPCHECK_SECRET_KEY" in run.stderr


def test_https_with_a_random_key_passes_every_deploy_check(tmp_path):
    run = django(
        tmp_path,
        "manage.py",
        "check",
        "--deploy",
        "--fail-level",
        "WARNING",
        LOOPCHECK_HTTPS="1",
        LOOPCHECK_SECRET_KEY=random_key(),
    )
    assert run.returncode == 0, run.stdout + run.stderr


def test_without_https_the_deploy_check_warns(tmp_path):
    run = django(tmp_path, "manage.py", "check", "--deploy", "--fail-level", "WARNING")
    assert run.returncode != 0
    for warning in ("W004", "W008", "W012", "W016"):
        assert warning in run.stdout + run.stderr


REQUESTS = """
import django
django.setup()
from django.test import Client
plain = Client().get("/login/")
print("plain", plain.status_code, plain.get("Location"))
proxied = Client().get("/login/", headers={"X-Forwarded-Proto": "https"})
print("proxied", proxied.status_code, proxied.get("Strict-Transport-Security"))
print("cookie-secure", proxied.cookies["csrftoken"]["secure"])
"""


def test_https_redirects_http_and_trusts_the_proxy_header(tmp_path):
    run = django(tmp_path, "-c", REQUESTS, LOOPCHECK_HTTPS="1", LOOPCHECK_SECRET_KEY=random_key())
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0] == "plain 301 https://testserver/login/"
    assert lines[1] == "proxied 200 max-age=31536000; includeSubDomains; preload"
    assert lines[2] == "cookie-secure True"


PRINT_KEY = "import webapp.settings as s; print(s.SECRET_KEY)"


def test_without_a_key_one_is_made_once_readable_by_the_owner_only(tmp_path):
    first = django(tmp_path, "-c", PRINT_KEY)
    second = django(tmp_path, "-c", PRINT_KEY)
    assert first.returncode == 0, first.stderr
    key = first.stdout.strip()
    assert key == second.stdout.strip()
    path = tmp_path / "var" / "secret-key"
    assert path.read_text().strip() == key
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    # The key Django itself would accept for production: long, varied, not "django-insecure-".
    from django.core.checks.security.base import _check_secret_key

    assert _check_secret_key(key)
    other = django(tmp_path / "elsewhere", "-c", PRINT_KEY)
    assert other.stdout.strip() != key


def test_a_given_key_is_used_and_none_is_made(tmp_path):
    key = random_key()
    run = django(tmp_path, "-c", PRINT_KEY, LOOPCHECK_SECRET_KEY=key)
    assert run.stdout.strip() == key
    assert not (tmp_path / "var" / "secret-key").exists()


def test_the_login_rate_is_read_from_the_environment_and_checked(tmp_path):
    show = "import webapp.settings as s; print(s.REST_FRAMEWORK['DEFAULT_THROTTLE_RATES'])"
    run = django(tmp_path, "-c", show, LOOPCHECK_LOGIN_RATE="5/hour")
    assert run.stdout.strip() == "{'login': '5/hour'}"
    bad = django(tmp_path, "-c", show, LOOPCHECK_LOGIN_RATE="five")
    assert bad.returncode != 0 and "LOOPCHECK_LOGIN_RATE='five' is no rate" in bad.stderr


FAILING_VIEW = """
import django
django.setup()
from django.test import Client
from django.urls import clear_url_caches, path
import webapp.urls

def boom(request):
    raise RuntimeError("boom-7f3a")

webapp.urls.urlpatterns.insert(0, path("boom/", boom))
clear_url_caches()
print(Client(raise_request_exception=False).get("/boom/").status_code)
"""


def test_a_500_is_logged_to_stderr_with_its_traceback(tmp_path):
    run = django(tmp_path, "-c", FAILING_VIEW, LOOPCHECK_SECRET_KEY=random_key())
    assert run.stdout.strip() == "500", run.stderr
    err = run.stderr
    assert "ERROR django.request: Internal Server Error: /boom/" in err
    assert "Traceback (most recent call last):" in err
    assert "in boom\nRuntimeError: boom-7f3a" in err  # the frame that raised, then the error
