"""The model library (``models``) as the engine uses it: bundled FMUs by name, built on first
use, and the library's build errors as the engine's FmuError.

The arrows run one way: the engine imports the model library, which imports nothing of the
engine.
"""

from __future__ import annotations

from pathlib import Path

import models
from assessment.errors import FmuError


def fmu_path(name: str, *, fmi_version: str = "2.0") -> Path:
    """The FMU of bundled model ``name`` (built first when missing or older than its sources).

    Raises FmuError with the library's code (model_unknown, gcc_missing, model_build_failed,
    ...) when it cannot be built."""
    try:
        return Path(models.fmu_path(name, fmi_version=fmi_version))
    except models.BuildError as exc:
        raise FmuError(exc.message, code=exc.code) from exc
