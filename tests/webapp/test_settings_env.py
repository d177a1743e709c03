"""Settings that fail loudly: a mistyped environment variable stops the process with its name
and value, instead of being taken as off, as zero or as the default."""

from __future__ import annotations

import pytest
from django.core.exceptions import ImproperlyConfigured

from tests.webapp.test_production import django
from webapp.env import env_bool, env_float, env_int, env_list, env_str


@pytest.mark.parametrize(
    ("text", "value"),
    [("1", True), ("TRUE", True), (" yes ", True), ("on", True), ("0", False), ("Off", False)],
)
def test_a_switch_reads_the_usual_words(monkeypatch, text, value):
    monkeypatch.setenv("LOOPCHECK_SWITCH", text)
    assert env_bool("LOOPCHECK_SWITCH", not value) is value


def test_unset_or_blank_gives_the_default(monkeypatch):
    monkeypatch.delenv("LOOPCHECK_X", raising=False)
    assert env_bool("LOOPCHECK_X", True) is True
    assert env_int("LOOPCHECK_X", 7) == 7
    assert env_float("LOOPCHECK_X", 2.5) == 2.5
    assert env_str("LOOPCHECK_X", "d") == "d"
    monkeypatch.setenv("LOOPCHECK_X", "  ")
    assert env_int("LOOPCHECK_X", 7) == 7
    assert env_str("LOOPCHECK_X", "d") == ""  # a text set to blanks is empty, not the default


@pytest.mark.parametrize(
    ("reader", "text", "words"),
    [
        (lambda n: env_bool(n), "maybe", "is not a switch"),
        (lambda n: env_int(n, 1), "2.5", "is not a whole number"),
        (lambda n: env_int(n, 1, minimum=1), "0", "of at least 1"),
        (lambda n: env_float(n, 1.0), "ten", "is not a number"),
        (lambda n: env_float(n, 1.0), "-3", "greater than 0"),
        (lambda n: env_float(n, 1.0), "nan", "greater than 0"),
        (lambda n: env_float(n, 1.0), "inf", "greater than 0"),
    ],
)
def test_a_bad_value_names_the_variable_and_the_value(monkeypatch, reader, text, words):
    monkeypatch.setenv("LOOPCHECK_X", text)
    with pytest.raises(ImproperlyConfigured) as exc:
        reader("LOOPCHECK_X")
    assert f"LOOPCHECK_X={text!r}" in str(exc.value) and words in str(exc.value)


def test_a_list_drops_blanks(monkeypatch):
    monkeypatch.setenv("LOOPCHECK_X", " a.example, ,b.example ")
    assert env_list("LOOPCHECK_X") == ["a.example", "b.example"]


def test_a_mistyped_setting_stops_the_process(tmp_path):
    run = django(tmp_path, "manage.py", "check", LOOPCHECK_DEBUG="yes please")
    assert run.returncode != 0
    assert "ImproperlyConfigured: LOOPCHECK_DEBUG='yes please' is not a switch" in run.stderr
    run = django(tmp_path, "manage.py", "check", LOOPCHECK_LEASE_S="45s")
    assert "ImproperlyConfigured: LOOPCHECK_LEASE_S='45s' is not a number" in run.stderr


def test_the_modules_that_used_the_environment_read_the_settings(tmp_path):
    show = (
        "import django; django.setup()\n"
        "from webapp.assessments import tasks, watchdog\n"
        "from webapp.assessments.management.commands import serve\n"
        "print(watchdog.LEASE_S, watchdog.SWEEP_S, tasks.BATCH_SOFT_LIMIT_S, serve.LIVE_CONCURRENCY)\n"
    )
    run = django(
        tmp_path,
        "-c",
        show,
        LOOPCHECK_LEASE_S="3",
        LOOPCHECK_SWEEP_S="0.5",
        LOOPCHECK_BATCH_TIME_LIMIT_S="120",
        LOOPCHECK_LIVE_CONCURRENCY="2",
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["3.0", "0.5", "120.0", "2"]
