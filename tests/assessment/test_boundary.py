"""The engine stays framework-free: importing it loads no web, task-queue or broker library."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import assessment

FORBIDDEN = ("django", "celery", "redis", "kombu", "webapp", "rest_framework")
PACKAGE = Path(assessment.__file__).parent


@pytest.mark.slow
def test_importing_every_engine_module_loads_no_framework():
    modules = sorted(
        "assessment." + ".".join(p.relative_to(PACKAGE).with_suffix("").parts)
        for p in PACKAGE.rglob("*.py")
        if p.name not in ("__init__.py", "__main__.py")
    )
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        f"bad = sorted({{n.split('.')[0] for n in sys.modules}} & set({FORBIDDEN!r}))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"assessment imports {out.stdout.strip()}"


@pytest.mark.slow
def test_no_engine_source_names_a_framework():
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert offenders == []


def test_the_command_line_starts_without_scipy():
    # scipy costs a third of a second per process; the engine's searches are its own and only
    # the optional samplers and the differential-evolution baseline import it when used
    code = (
        "import sys, assessment.cli, assessment.pipeline\n"
        "print(sorted(n for n in sys.modules if n.split('.')[0] == 'scipy')[:3])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
