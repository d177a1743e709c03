"""Imports run one way: the engine imports the model library, which imports nothing of the
engine; controller_fmu reads a config without importing the config module that imports it."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_the_model_library_imports_nothing_of_the_engine():
    offenders = {
        p.relative_to(ROOT).as_posix(): sorted(n for n in _imports(p) if n.startswith("assessment"))
        for p in (ROOT / "models").glob("*.py")
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_controller_fmu_does_not_import_config():
    assert "assessment.config.loading" not in _imports(
        ROOT / "assessment" / "loop" / "controller_fmu.py"
    )
