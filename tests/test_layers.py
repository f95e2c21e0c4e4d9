"""The layering of ``src/dvao`` (README, "Layers"): every import, at module level or inside a
function, points to the same layer or a lower one, and no two modules import each other, directly or
round a loop. Read from the source with ``ast``; nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

LAYERS = {
    "base": (
        "errors",
        "atomic",
        "serialize",
        "resources",
        "samples",
        "_version",
        "timing",
        "paper",
    ),
    "compute": ("volume", "tf", "ao", "nn", "metrics", "render"),
    "orchestration": ("models", "data", "train", "infer", "outofcore", "compare"),
    "edges": ("cli", "viewer", "bench", "api"),
}
"""Lowest first. ``api`` (the notebook functions that ``import dvao`` hands on) is a way in, as the
command line is; so is the package face ``dvao/__init__.py`` itself (:data:`ROOT_RANK`)."""

RANK = {part: rank for rank, parts in enumerate(LAYERS.values()) for part in parts}

KNOWN_UPWARD: dict[tuple[str, str], str] = {}
"""Imports to a higher layer that are allowed, ``(module, target): reason``: none."""

ROOT = "dvao"
ROOT_RANK = RANK["api"]
"""The package face hands on the notebook API (:mod:`dvao.api`): it sits with the edges, so no
module below may import it (``__version__`` is :mod:`dvao._version`)."""


def modules() -> dict[str, tuple[Path, bool]]:
    """Every module under src/dvao: dotted name → (file, is a package)."""
    out = {}
    for path in sorted((SRC / ROOT).rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        package = parts[-1] == "__init__"
        if package:
            parts = parts[:-1]
        out[".".join(parts)] = (path, package)
    return out


def _owner(name: str, known: dict) -> str:
    """The module that defines ``name``: itself, or the nearest package or module above it."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name


def import_graph() -> dict[str, set[str]]:
    """Module → the modules it imports (anywhere in the file: functions, ``if`` blocks too).

    ``from P import X`` is an edge to ``P.X`` when that is a module, else to ``P``; importing
    ``P.M`` does not count as importing ``P`` (Python runs ``P/__init__.py`` first, but that is not
    a dependency that the importing code chose).
    """
    known = modules()
    graph: dict[str, set[str]] = {}
    for name, (path, package) in known.items():
        here = name if package else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets.update(_owner(a.name, known) for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here.split(".")[: len(here.split(".")) - node.level + 1]
                    source = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    source = node.module or ""
                for a in node.names:
                    full = f"{source}.{a.name}"
                    targets.add(full if full in known else _owner(source, known))
        graph[name] = {t for t in targets if t and t != name and t.split(".")[0] == ROOT}
    return graph


def rank(module: str) -> int:
    if module == ROOT:
        return ROOT_RANK
    return RANK[module.split(".")[1]]


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iteratively)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        m = stack.pop()
                        on_stack.discard(m)
                        component.append(m)
                        if m == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def test_every_module_has_a_layer():
    unmapped = [m for m in modules() if m != ROOT and m.split(".")[1] not in RANK]
    assert not unmapped, f"modules in no layer (add them to LAYERS): {unmapped}"


def test_no_import_points_to_a_higher_layer():
    graph = import_graph()
    upward = sorted(
        f"{m} -> {t}"
        for m, targets in graph.items()
        for t in targets
        if rank(t) > rank(m) and (m, t) not in KNOWN_UPWARD
    )
    assert not upward, "imports to a higher layer:\n" + "\n".join(upward)


def test_known_exceptions_are_still_needed():
    graph = import_graph()
    stale = [pair for pair in KNOWN_UPWARD if pair[1] not in graph.get(pair[0], ())]
    assert not stale, f"exceptions that no longer happen (remove them): {stale}"


def test_no_import_cycle():
    found = cycles(import_graph())
    assert not found, "modules that import each other round a loop:\n" + "\n".join(
        " <-> ".join(c) for c in found
    )


def test_the_graph_sees_function_level_imports():
    # dvao.ao.monte_carlo reaches the device backends only inside monte_carlo_ao.
    graph = import_graph()
    assert "dvao.ao.devices" in graph["dvao.ao.monte_carlo"]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
