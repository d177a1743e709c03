"""The engine's settings from environment variables: the limits it applies and its cache.

Each is read when it is used (a test or a process may change it between runs) and spelled
whole here, the one place the engine reads the environment. An unset variable, or one set to
blanks, gives the default; a value that is not a finite number greater than 0 raises
SettingError naming the variable and the value.

Every variable, with its type and default, is in the table of docs/architecture.md.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path

from assessment.errors import SettingError


def number(name: str, default: float, env: Mapping[str, str] | None = None) -> float:
    """The variable ``name`` of ``env`` (default: this process's environment) as a finite
    number greater than 0; ``default`` when it is unset or blank."""
    text = (os.environ if env is None else env).get(name, "").strip()
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise SettingError(f"{name}={text!r} is not a finite number greater than 0")
    return value


def cache_dir() -> Path:
    """LOOPCHECK_CACHE_DIR, else ~/.cache/loopcheck."""
    text = os.environ.get("LOOPCHECK_CACHE_DIR", "").strip()
    return Path(text) if text else Path.home() / ".cache" / "loopcheck"


def config_max_bytes() -> int:
    """LOOPCHECK_CONFIG_MAX_KB in bytes (default 2048 kB)."""
    return int(number("LOOPCHECK_CONFIG_MAX_KB", 2048) * 1024)


def fmu_max_unpacked_bytes() -> int:
    """LOOPCHECK_FMU_MAX_UNPACKED_MB in bytes (default 2048 MB)."""
    return int(number("LOOPCHECK_FMU_MAX_UNPACKED_MB", 2048) * 2**20)


def max_steps_per_run() -> float:
    """LOOPCHECK_MAX_STEPS_PER_RUN (default 1e7 steps: about 1 GB of arrays)."""
    return number("LOOPCHECK_MAX_STEPS_PER_RUN", 1e7)


def max_simulated_steps() -> float:
    """LOOPCHECK_MAX_SIMULATED_STEPS (default 1e10 steps)."""
    return number("LOOPCHECK_MAX_SIMULATED_STEPS", 1e10)


def sandbox_limits(env: Mapping[str, str] | None = None) -> dict[str, float]:
    """The sandbox limits that ``env`` sets ({"stall_s", "memory_mb", "cpu_s"}, each only when
    its variable is set: the others keep the defaults of ``sandbox.Limits``)."""
    names = {
        "stall_s": "LOOPCHECK_SANDBOX_STALL_S",
        "memory_mb": "LOOPCHECK_SANDBOX_MEMORY_MB",
        "cpu_s": "LOOPCHECK_SANDBOX_CPU_S",
    }
    env = os.environ if env is None else env
    return {
        field: number(name, math.nan, env)
        for field, name in names.items()
        if env.get(name, "").strip()
    }
