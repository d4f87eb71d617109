"""The layout's rules, read off the source: import direction, no circles, the planner's surface.

Every import counts, at module level, inside functions and under ``if TYPE_CHECKING:``: a
lazy import that breaks a circle at run time still ties the two modules together.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("demobridge", "demobridge_env", "tasks", "retarget", "export", "perception")
# Lower index = lower layer. A package may import its own layer and those below it.
LAYERS = {
    "demobridge_env": 0,
    "tasks": 1,
    "retarget": 2,
    "perception": 2,
    "export": 3,
    "demobridge": 4,
}
MAX_LINES = 400  # most modules stay under 300; none may pass this


@cache
def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = path
    return out


def _imports(name: str, path: Path) -> set[str]:
    """The project modules ``name`` imports (the longest module each import names)."""
    mods = modules()
    is_pkg = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = name.split(".")
                keep = len(parts) - node.level + (1 if is_pkg else 0)
                base = ".".join(parts[:keep] + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        for imp in names:
            while imp and imp not in mods:
                imp = imp.rpartition(".")[0]
            if imp and imp != name and not name.startswith(imp + "."):
                found.add(imp)
    return found


@cache
def graph() -> dict[str, frozenset[str]]:
    return {name: frozenset(_imports(name, path)) for name, path in modules().items()}


def _circles(g: dict[str, frozenset[str]]) -> list[list[str]]:
    """Strongly connected sets of two or more modules (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in g:
        if root in index:
            continue
        work = [(root, iter(sorted(g[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in g:
                    continue
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(g[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def test_the_circle_finder_finds_a_circle() -> None:
    g = {"a": frozenset({"b"}), "b": frozenset({"c"}), "c": frozenset({"a"}), "d": frozenset()}
    assert _circles(g) == [["a", "b", "c"]]
    assert _circles({"a": frozenset({"b"}), "b": frozenset()}) == []


def test_no_module_is_in_an_import_circle() -> None:
    assert _circles(graph()) == []


def test_imports_only_go_down_between_packages() -> None:
    upward = [
        f"{name} -> {imp}"
        for name, targets in graph().items()
        for imp in targets
        if LAYERS[imp.split(".")[0]] > LAYERS[name.split(".")[0]]
    ]
    assert upward == []


def test_the_planner_imports_nothing_from_the_demonstration_side() -> None:
    outside = [
        f"{name} -> {imp}"
        for name, targets in graph().items()
        if name.startswith("retarget.planner")
        for imp in targets
        if imp.startswith("retarget.") and not imp.startswith("retarget.planner")
    ]
    assert outside == []


def test_the_rest_uses_the_planner_only_through_its_surface() -> None:
    inside = [
        f"{name} -> {imp}"
        for name, targets in graph().items()
        if not name.startswith("retarget.planner")
        for imp in targets
        if imp.startswith("retarget.planner.")
    ]
    assert inside == []


def test_the_benchmarks_sit_above_what_they_measure() -> None:
    """Only the command line (and the benchmarks themselves) import ``retarget.bench``."""
    users = [
        f"{name} -> {imp}"
        for name, targets in graph().items()
        if not name.startswith(("retarget.bench", "demobridge"))
        for imp in targets
        if imp.startswith("retarget.bench")
    ]
    assert users == []


def test_the_planner_surface_resolves() -> None:
    import retarget.planner as planner

    for name in planner.__all__:
        assert hasattr(planner, name), name
    assert planner.MotionPlanner.__module__ == "retarget.planner.motion"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        planner.nope  # noqa: B018


@pytest.mark.parametrize("pkg", PACKAGES)
def test_no_module_is_over_the_size_limit(pkg: str) -> None:
    long = {
        name: n
        for name, path in modules().items()
        if name.split(".")[0] == pkg
        and (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert long == {}


def test_no_module_uses_another_modules_private_names() -> None:
    """``from m import _x`` and ``m._x`` across modules: what two modules share is public."""
    found = []
    for name, path in modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        aliases: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(PACKAGES):
                for a in node.names:
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        found.append(f"{name}: from {node.module} import {a.name}")
                    aliases.add(a.asname or a.name)
            elif isinstance(node, ast.Import):
                aliases.update(
                    a.asname or a.name for a in node.names if a.name.startswith(PACKAGES)
                )
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
            ):
                found.append(f"{name}: {node.value.id}.{node.attr}")
    assert found == []
