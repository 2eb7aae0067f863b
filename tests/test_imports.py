"""The house has floors and no circles: app/'s imports, read from its source, run only downwards.

Every import counts (at module level, inside functions, under TYPE_CHECKING, and
``importlib.import_module("app....")`` or ``__import__`` with a literal name): a circle hidden in
a function is still a circle. A module may import its own area and the areas on lower floors only.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterator
from pathlib import Path

APP = Path(__file__).resolve().parents[1] / "app"

# app's areas from the lowest floor up (concepts below, mechanism above); areas of one floor may
# import each other (a circle between their modules is still refused)
FLOORS = (("files", "render_version"), ("config",), ("domains",), ("learning",), ("db",),
          ("render",), ("study",), ("bots",), ("export",), ("web",), ("evaluation",), ("admin",),
          ("lab",), ("main",), ("conformance",), ("commands", "scaffold"), ("cli",))
FLOOR = {area: i for i, floor in enumerate(FLOORS) for area in floor}


@functools.cache
def modules() -> dict[str, Path]:
    """{dotted name: file} of every module under app/ (a package is its __init__)."""
    found = {}
    for path in APP.rglob("*.py"):
        parts = list(path.relative_to(APP.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def imported(name: str, path: Path, known: dict[str, Path]) -> Iterator[str]:
    """The app modules that module `name` imports, anywhere in its file."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                yield sub if sub in known else base
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(
                node.func, "id", None)) in ("import_module", "__import__") and node.args
                and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            yield node.args[0].value


@functools.cache
def graph() -> dict[str, set[str]]:
    """{module: the app modules it imports} (a module's own package is not an import of it)."""
    known = modules()
    edges: dict[str, set[str]] = {}
    for name, path in known.items():
        targets = edges.setdefault(name, set())
        for target in imported(name, path, known):
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target.startswith("app.") and target != name and \
                    not name.startswith(target + "."):
                targets.add(target)
    return edges


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def area(module: str) -> str:
    """The area of `module`: app/'s subpackage or top-level module that holds it."""
    return module.split(".")[1]


def test_app_has_no_import_circles():
    assert circles(graph()) == []


def test_every_area_has_a_floor():
    unknown = sorted({area(m) for m in modules() if m != "app"} - set(FLOOR))
    assert not unknown, f"give {unknown} a floor in tests/test_imports.py FLOORS"


def upward(edges: dict[str, set[str]]) -> list[str]:
    """The imports from an area to one on a higher floor ("a -> b")."""
    return sorted(f"{a} -> {b}" for a, targets in edges.items() if a != "app" for b in targets
                  if FLOOR.get(area(b), -1) > FLOOR.get(area(a), len(FLOORS)))


def test_no_import_runs_up_a_floor():
    assert upward(graph()) == []


def test_the_checks_see_a_circle_and_an_upward_import():
    edges = {"app.study.a": {"app.study.b"}, "app.study.b": {"app.study.a", "app.web.x"},
             "app.web.x": {"app.db.models"}}
    assert circles(edges) == [["app.study.a", "app.study.b"]]
    assert upward(edges) == ["app.study.b -> app.web.x"]
