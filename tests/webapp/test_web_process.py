"""The web process never loads FMU code: from the URL map (every page and API view) and the
apps Django loads, no module of the FMU layer is reachable through the imports that run when
a module loads, and a web process that has loaded every view has none of them in memory.

Whatever a page needs simulated goes to a worker (e.g. the replay of a measured step,
``webapp/measured/replays.py``); the task modules, which do load the FMU layer, are sent
tasks by name."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections import deque

from tests.webapp.test_import_graph import ROOT, _project_modules, import_graph

#: The modules that load or run an FMU's binary: the FMU layer, the closed loop, the sandbox,
#: and what drives them (the pipeline, the replay of a measured step, the calibration). fmpy's
#: own wrappers load with its model description reader (plain XML), which the checks of a
#: config and an upload use; they load no binary by themselves.
FMU_LAYER = {
    "assessment.fmi.fmu",
    "assessment.fmi.fmu_instance",
    "assessment.fmi.fmu_fmi",
    "assessment.fmi.fmu_fmi2",
    "assessment.fmi.fmu_fmi3",
    "assessment.fmi.fmu_me",
    "assessment.fmi.rawcalls",
    "assessment.loop.cosim",
    "assessment.loop.sandbox",
    "assessment.loop.native",
    "assessment.pipeline",
    "assessment.measured.replay",
    "assessment.measured.calibration",
    "assessment.loop.scenario",
}


def _included(module: str) -> set[str]:
    """The URL modules that ``module`` names in ``include("...")``."""
    path = _project_modules()[module]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if (
            isinstance(node, ast.Call)
            and getattr(node.func, "id", None) == "include"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            out.add(node.args[0].value)
    return out


def web_roots() -> set[str]:
    """What a web process loads on its own: the URL map with every URL module it includes, the
    WSGI entry, and each app's models, admin, apps and template tags."""
    roots, todo = set(), deque(["webapp.urls"])
    while todo:
        m = todo.popleft()
        if m not in roots:
            roots.add(m)
            todo.extend(_included(m))
    modules = _project_modules()
    roots.add("webapp.wsgi")
    roots.update(
        m
        for m in modules
        if m.startswith("webapp.")
        and m.rsplit(".", 1)[-1] in ("models", "admin", "apps")
        or ".templatetags." in m
    )
    return roots


def reachable(graph: dict[str, set[str]], roots: set[str]) -> dict[str, str | None]:
    """Every module reachable from ``roots``, with the module that imports it first."""
    came: dict[str, str | None] = {r: None for r in roots}
    todo = deque(sorted(roots))
    while todo:
        v = todo.popleft()
        for w in sorted(graph.get(v, ())):
            if w not in came:
                came[w] = v
                todo.append(w)
    return came


def _chain(came: dict[str, str | None], m: str) -> str:
    chain = [m]
    while came[chain[-1]] is not None:
        chain.append(came[chain[-1]])
    return " <- ".join(chain)


def test_the_walk_finds_a_path_into_the_fmu_layer_when_there_is_one():
    graph = {"v": {"a"}, "a": {"assessment.loop.cosim"}, "assessment.loop.cosim": set()}
    came = reachable(graph, {"v"})
    assert _chain(came, "assessment.loop.cosim") == "assessment.loop.cosim <- a <- v"
    # and the real graph: the worker's task modules do reach it
    assert "assessment.measured.replay" in reachable(
        import_graph(inner=True), {"webapp.measured.tasks"}
    )


def test_the_roots_are_every_url_module_and_the_apps():
    roots = web_roots()
    for m in (
        "webapp.measured.urls",
        "webapp.live.api_urls",
        "webapp.sites.urls",
        "webapp.measured.apps",
        "webapp.assessments.models",
    ):
        assert m in roots


def test_no_view_reaches_the_fmu_layer():
    came = reachable(import_graph(inner=False), web_roots())
    found = sorted(m for m in came if m in FMU_LAYER)
    assert found == [], "the web process loads FMU code: " + "; ".join(
        _chain(came, m) for m in found
    )


PROBE = """
import json, sys
import django
django.setup()
from django.urls import get_resolver
def walk(patterns):
    for p in patterns:
        if hasattr(p, "url_patterns"):
            walk(p.url_patterns)
        else:
            p.callback
walk(get_resolver().url_patterns)
import webapp.wsgi
print(json.dumps(sorted(sys.modules)))
"""


def test_a_web_process_with_every_view_loaded_has_no_fmu_code_in_memory():
    env = {"DJANGO_SETTINGS_MODULE": "webapp.settings", "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    loaded = set(json.loads(out.stdout.strip().splitlines()[-1]))
    assert "webapp.measured.views" in loaded and "webapp.live.api" in loaded
    assert sorted(loaded & FMU_LAYER) == []
    assert not any(m.endswith(".tasks") and m.startswith("webapp.") for m in loaded)
