"""Imports sit at the top of their module: an import inside a function hides an arrow of the
import graph, so each one that stays says why in a comment on its line or the lines just
above it (an optional dependency, a start-up time measured, Django's app registry)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("assessment", "webapp", "models")
#: How many lines above an import its reason may stand (a comment of a few lines).
REASON_LINES = 3


def inner_imports(source: str) -> list[tuple[int, int, str]]:
    """(first line, last line, text) of every import inside a function of ``source``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            found += [
                (m.lineno, m.end_lineno, ast.unparse(m))
                for m in ast.walk(node)
                if isinstance(m, ast.Import | ast.ImportFrom)
            ]
    return found


def unexplained(source: str) -> list[tuple[int, str]]:
    lines = source.splitlines()
    return [
        (first, text)
        for first, last, text in inner_imports(source)
        if not any("#" in line for line in lines[max(0, first - 1 - REASON_LINES) : last])
    ]


def test_every_import_inside_a_function_says_why():
    missing = [
        f"{path.relative_to(ROOT)}:{line} {text}"
        for package in PACKAGES
        for path in sorted((ROOT / package).rglob("*.py"))
        if "migrations" not in path.parts and "build" not in path.parts
        for line, text in unexplained(path.read_text())
    ]
    assert not missing, "imports inside functions without a reason:\n" + "\n".join(missing)


def test_the_check_sees_an_import_without_a_reason_and_one_with_it():
    source = (
        "import os\n\n\n"
        "def f():\n    import json\n    return json\n\n\n"
        "def g():\n    # scipy takes a second to import\n    import scipy\n    return scipy\n"
    )
    assert [line for line, _ in unexplained(source)] == [5]
    assert len(inner_imports(source)) == 2
