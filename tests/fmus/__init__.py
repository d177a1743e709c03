"""Test-only models, built from their C sources with the models/ builder (never bundled)."""

from __future__ import annotations

from pathlib import Path

FMUS_DIR = Path(__file__).resolve().parent


def build_test_fmu(name: str, out_dir: Path, *, fmi_version: str = "2.0") -> Path:
    """Build tests/fmus/<name> into ``out_dir``; returns the FMU's path."""
    from models.builder import build_fmu
    from models.spec import load_spec

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    return build_fmu(load_spec(FMUS_DIR / name), fmi_version, Path(out_dir))
