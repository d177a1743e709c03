"""What a newcomer reads first is complete: docs/architecture.md names every module of the
engine, the web app and the model library, the README's Layout names every package, and the
table of environment variables holds every LOOPCHECK_ name of the code, each read in one of
the two places that read the environment."""

from __future__ import annotations

import ast
import re
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("assessment", "webapp", "models")
ARCHITECTURE = ROOT / "docs" / "architecture.md"
#: The only modules that read environment variables: the web app's settings (with their typed
#: readers, which take the name as an argument) and the engine's reader.
READERS = {"webapp/settings.py", "webapp/env.py", "assessment/environment.py"}
#: LOOPCHECK_ names that are no environment variables: the C preprocessor switch that the
#: generated model header puts around the FMI glue's part.
NOT_VARIABLES = {"LOOPCHECK_GLUE"}
#: The section of docs/architecture.md that names the modules of each package.
SECTIONS = {
    "assessment": "The method, step by step",
    "webapp": "The web app",
    "models": "Adding a model",
}
NAME = re.compile(r"LOOPCHECK_[A-Z0-9_]*[A-Z0-9]")


def _modules() -> list[Path]:
    """Every Python module of the packages, apart from package markers, command-line entry
    points and Django's numbered migrations."""
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT)
            if "migrations" in rel.parts or rel.parts[:2] == ("models", "build"):
                continue
            if path.name in ("__init__.py", "__main__.py"):
                continue
            found.append(rel)
    return found


def _section(text: str, title: str) -> str:
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start : end if end >= 0 else None]


def _named(rel: Path, text: str, ambiguous: set[str]) -> bool:
    """A module is named by its path (``webapp/api/views.py``), its path below its package
    (``api/views.py``, ``kpi.py``), its dotted name (``webapp.api.views``) or, when no other
    module of its package has its name, by `name` alone."""
    for path in (rel.as_posix(), rel.relative_to(rel.parts[0]).as_posix()):
        if re.search(r"(?<![\w/.])" + re.escape(path) + r"(?!\w)", text):
            return True
    if ".".join(rel.with_suffix("").parts) in text:
        return True
    return rel.stem not in ambiguous and f"`{rel.stem}`" in text


def test_architecture_names_every_module():
    text = ARCHITECTURE.read_text()
    missing = []
    for package, title in SECTIONS.items():
        section = _section(text, title)
        modules = [m for m in _modules() if m.parts[0] == package]
        counts = Counter(m.stem for m in modules)
        ambiguous = {stem for stem, n in counts.items() if n > 1}
        missing += [str(m) for m in modules if not _named(m, section, ambiguous)]
    assert not missing, (
        f"docs/architecture.md does not name {missing} in the section of its package (a name "
        "that several modules of a package share is given with its folder: `api/views.py`)"
    )


def test_the_readme_layout_names_every_package():
    layout = _section((ROOT / "README.md").read_text(), "Layout")
    packages = sorted(
        p.parent.relative_to(ROOT).as_posix()
        for package in PACKAGES
        for p in (ROOT / package).glob("*/__init__.py")
        if p.parent.name not in ("migrations", "management", "templatetags", "build")
    )
    missing = [
        p
        for p in [*PACKAGES, *packages]
        if not any(form in layout for form in (f"`{p}/`", f"`{p}`", f"`{Path(p).name}/`"))
    ]
    assert not missing, f"the README's Layout section does not name {missing}"


def _code_files() -> list[Path]:
    return [
        p
        for package in PACKAGES
        for p in sorted((ROOT / package).rglob("*.py"))
        if p.relative_to(ROOT).parts[:2] != ("models", "build")
    ]


def test_every_variable_of_the_code_is_in_the_table():
    table = _section(ARCHITECTURE.read_text(), "Settings")
    documented = set(re.findall(r"^\| `(LOOPCHECK_[A-Z0-9_]+)` \|", table, re.M))
    used = {}
    for path in _code_files():
        for name in NAME.findall(path.read_text()):
            used.setdefault(name, path.relative_to(ROOT).as_posix())
    missing = {n: where for n, where in used.items() if n not in documented | NOT_VARIABLES}
    assert not missing, f"not in the table of docs/architecture.md (## Settings): {missing}"
    stale = documented - set(used)
    assert not stale, f"in the table but read nowhere: {sorted(stale)}"


def _environment_reads(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, name) of every os.environ.get/[...]/setdefault/pop and os.getenv of a
    LOOPCHECK_ name, and every LOOPCHECK_ name built from pieces (an f-string)."""
    found = []
    for node in ast.walk(tree):
        key = None
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.args:
            owner = node.func.value
            environ = isinstance(owner, ast.Attribute | ast.Name) and (
                getattr(owner, "attr", None) == "environ" or getattr(owner, "id", None) == "environ"
            )
            if (environ and node.func.attr in ("get", "setdefault", "pop")) or (
                node.func.attr == "getenv"
            ):
                key = node.args[0]
        elif isinstance(node, ast.Subscript) and getattr(node.value, "attr", None) == "environ":
            key = node.slice
        if isinstance(key, ast.Constant) and str(key.value).startswith("LOOPCHECK_"):
            found.append((node.lineno, key.value))
        if isinstance(node, ast.JoinedStr) and node.values:
            head = node.values[0]
            if isinstance(head, ast.Constant) and str(head.value).startswith("LOOPCHECK_"):
                found.append((node.lineno, f"{head.value}..."))
    return found


def test_variables_are_read_in_the_settings_or_the_engines_reader_only():
    elsewhere = []
    for path in _code_files():
        rel = path.relative_to(ROOT).as_posix()
        if rel in READERS:
            continue
        for line, name in _environment_reads(ast.parse(path.read_text())):
            elsewhere.append(f"{rel}:{line} {name}")
    assert not elsewhere, (
        "read outside webapp/settings.py and assessment/environment.py (use django.conf.settings "
        f"or the engine's reader): {elsewhere}"
    )


def test_the_read_check_sees_the_ways_a_variable_is_read():
    code = (
        "import os\n"
        "a = os.environ.get('LOOPCHECK_A')\n"
        "b = os.environ['LOOPCHECK_B']\n"
        "c = os.getenv('LOOPCHECK_C', '1')\n"
        "d = env.get(f'LOOPCHECK_D_{x}')\n"
        "e = os.environ.get('HOME')\n"
    )
    names = [name for _, name in _environment_reads(ast.parse(code))]
    assert sorted(names) == ["LOOPCHECK_A", "LOOPCHECK_B", "LOOPCHECK_C", "LOOPCHECK_D_..."]
