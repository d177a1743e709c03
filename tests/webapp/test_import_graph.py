"""No import circle among the project's modules: every import a module makes, when it loads or
inside a function (all but those under ``if TYPE_CHECKING``, which annotations alone need),
makes a graph without a cycle. An import inside a function is an arrow all the same: it only
runs later."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("assessment", "webapp", "models")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _project_modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            if "migrations" not in path.parts:
                found[_module_name(path)] = path
    return found


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_statements(node: ast.AST, *, inner: bool = True):
    """Every import statement under ``node``, but for those under ``if TYPE_CHECKING``; with
    ``inner`` False, only those that run when the module loads (none inside a function)."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.Import | ast.ImportFrom):
            yield child
        elif isinstance(child, ast.If) and _is_type_checking(child):
            for part in child.orelse:
                yield from _import_statements(part, inner=inner)
        elif inner or not isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            yield from _import_statements(child, inner=inner)


def _imported(name: str, path: Path, modules: dict[str, Path], inner: bool = True) -> set[str]:
    """The project modules that loading module ``name`` imports (packages on the way too; its
    own enclosing packages are loaded before it, so they are no edge)."""
    is_package = path.name == "__init__.py"
    targets: set[str] = set()
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in _import_statements(tree, inner=inner):
        if isinstance(node, ast.Import):
            targets.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")
                anchor = anchor[: len(anchor) - node.level + (1 if is_package else 0)]
                base = ".".join([*anchor, base] if base else anchor)
            targets.add(base)
            targets.update(f"{base}.{a.name}" for a in node.names)
    out = set()
    for target in targets:
        parts = target.split(".")
        out.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))
    own = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 2)}
    return {m for m in out if m in modules and m not in own}


def _pop_group(stack: list[str], on_stack: set[str], root: str) -> list[str]:
    """The strongly connected group whose root is ``root``: the stack down to it."""
    group = []
    while True:
        w = stack.pop()
        on_stack.discard(w)
        group.append(w)
        if w == root:
            return group


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle through each strongly connected group of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = _pop_group(stack, on_stack, v)
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return groups


def import_graph(*, inner: bool = True) -> dict[str, set[str]]:
    """Module -> the project modules it imports; with ``inner`` False, only the imports that
    run when it loads (what a process has in memory once it imported it)."""
    modules = _project_modules()
    return {name: _imported(name, path, modules, inner) for name, path in modules.items()}


def test_the_checker_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_sees_the_imports_it_must():
    graph = import_graph()
    assert "webapp.assessments.models" in graph["webapp.assessments.tasks"]
    assert "assessment.pipeline" in graph["assessment.cli"]


def test_imports_inside_functions_count_and_type_checking_ones_do_not():
    tree = ast.parse(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    import a\n"
        "def f():\n    import b\n    if x:\n        from c import d\n"
        "class K:\n    def g(self):\n        import e\n"
    )
    found = {getattr(n, "module", None) or n.names[0].name for n in _import_statements(tree)}
    assert found == {"typing", "b", "c", "e"}
    loaded = _import_statements(tree, inner=False)
    assert {getattr(n, "module", None) or n.names[0].name for n in loaded} == {"typing"}


def test_no_module_imports_itself_back():
    cycles = _cycles(import_graph())
    assert cycles == [], "import circles: " + "; ".join(" <-> ".join(c) for c in cycles)
