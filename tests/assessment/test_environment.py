"""The engine's settings: read when used, a bad value refused with the variable's name."""

from __future__ import annotations

import pytest

from assessment import environment
from assessment.config import jsonguard
from assessment.errors import SettingError
from assessment.loop.sandbox import Limits


def test_unset_or_blank_gives_the_default(monkeypatch):
    monkeypatch.delenv("LOOPCHECK_CONFIG_MAX_KB", raising=False)
    assert jsonguard.max_bytes() == 2048 * 1024
    monkeypatch.setenv("LOOPCHECK_CONFIG_MAX_KB", " ")
    assert jsonguard.max_bytes() == 2048 * 1024
    monkeypatch.setenv("LOOPCHECK_CONFIG_MAX_KB", "0.5")
    assert jsonguard.max_bytes() == 512


@pytest.mark.parametrize("text", ["lots", "0", "-1", "nan", "inf"])
def test_a_bad_limit_names_the_variable_and_the_value(monkeypatch, text):
    monkeypatch.setenv("LOOPCHECK_MAX_STEPS_PER_RUN", text)
    with pytest.raises(SettingError) as exc:
        environment.max_steps_per_run()
    assert exc.value.code == "setting_invalid"
    assert f"LOOPCHECK_MAX_STEPS_PER_RUN={text!r}" in exc.value.message


def test_the_sandbox_keeps_its_defaults_for_what_is_unset():
    limits = Limits.from_env({"LOOPCHECK_SANDBOX_STALL_S": "5"})
    assert (limits.stall_s, limits.memory_mb, limits.cpu_s) == (5.0, Limits.memory_mb, 3600.0)
    with pytest.raises(ValueError, match="LOOPCHECK_SANDBOX_MEMORY_MB='-5'"):
        Limits.from_env({"LOOPCHECK_SANDBOX_MEMORY_MB": "-5"})


def test_the_cache_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("LOOPCHECK_CACHE_DIR", str(tmp_path))
    assert environment.cache_dir() == tmp_path
    monkeypatch.setenv("LOOPCHECK_CACHE_DIR", "")
    assert environment.cache_dir().parts[-2:] == (".cache", "loopcheck")
