"""Loopcheck's model library: plants of building services as FMUs built from our own C sources.

``fmu_path("reheater")`` gives the path of a bundled model's FMU (FMI 2.0; pass
``fmi_version="3.0"`` for FMI 3.0), building it with gcc when it is missing or older than its
sources. ``python -m models build`` builds all of them into ``models/build/``.
"""

from .builder import BUILD_DIR, BuildError, build, fmu_path, list_models
from .spec import MODELS_DIR

__all__ = ["BUILD_DIR", "MODELS_DIR", "BuildError", "build", "fmu_path", "list_models"]
