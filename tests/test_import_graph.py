"""No module of ``lgrl`` imports one that imports it back, directly or around a loop, even inside a
function: a cycle means two concepts without a clear home (issue 20), and a function-level import
only hides it from Python, not from the reader."""

from __future__ import annotations

import ast
from pathlib import Path

import lgrl

SRC = Path(lgrl.__file__).resolve().parent.parent


def modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its own name)."""
    found = {}
    for path in (SRC / "lgrl").rglob("*.py"):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def imported(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The ``lgrl`` modules ``name`` imports anywhere in its file (a name imported from a package
    counts as that submodule when it is one, else as the package)."""

    def owner(dotted: str) -> str | None:
        while dotted and dotted not in known:
            dotted = dotted.rpartition(".")[0]
        return dotted or None

    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets: set[str | None] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets |= {owner(a.name) for a in node.names if a.name.startswith("lgrl")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, *([node.module] if node.module else [])])
            if base.startswith("lgrl"):
                targets |= {owner(f"{base}.{a.name}") for a in node.names}
    return {t for t in targets if t is not None and t != name}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_detector_finds_a_cycle_through_three_modules() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set()}
    assert cycles(graph) == [["a", "b", "c"]]


def test_the_lgrl_import_graph_has_no_cycle() -> None:
    known = modules()
    assert "lgrl.primitives.registry" in known and "lgrl.planning.plan" in known
    graph = {name: imported(name, path, known) for name, path in known.items()}
    # The graph is read, not empty: the registry is above the primitives it registers.
    assert "lgrl.primitives.pick" in graph["lgrl.primitives.registry"]
    found = cycles(graph)
    described = [
        " ; ".join(f"{m} -> {', '.join(sorted(graph[m] & set(c)))}" for m in c) for c in found
    ]
    assert not found, "import cycles: " + " | ".join(described)
