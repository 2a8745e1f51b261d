"""The package's import graph has no circle: every import, at module level or inside a
function, read from the source (``tests/test_architecture.py``'s parser); a module's own
parent packages do not count (Python imports them first anyway)."""

from __future__ import annotations

import ast

from test_architecture import MODULES, _imports, _own


def _graph() -> dict[str, set[str]]:
    graph = {}
    for module, path in MODULES.items():
        parents = {module.rsplit(".", k)[0] for k in range(1, module.count(".") + 1)}
        targets = {_own(n) for n in _imports(module, path) if n.split(".")[0] == "torus_fmu"}
        graph[module] = targets - parents - {None, module}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circles_in_the_package():
    assert _cycles(_graph()) == []


def test_no_module_imports_a_private_name_of_another():
    """``from torus_fmu.x import _name`` (or ``x._name``) across modules: shared pieces
    are public names of a module both sides import."""
    bad = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "")
                                                     .startswith("torus_fmu")):
                bad += [f"{module}: from {'.' * node.level}{node.module or ''} import {a.name}"
                        for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
    assert not bad, bad
