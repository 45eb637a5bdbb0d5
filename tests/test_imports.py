"""The package's import graph: no cycle, and no module importing another module's private name.

The graph is read from the source (every ``import`` outside an ``if TYPE_CHECKING:`` block,
at module top or inside a function), one node per module; importing ``cmcfit.a.b`` is an edge
to ``cmcfit.a.b`` only, not to the packages above it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "cmcfit"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, module: str, is_package: bool):
    """(target module, imported names) of every import outside TYPE_CHECKING blocks."""
    out = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.Import):
                out.extend((a.name, ()) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    pkg = module.split(".") if is_package else module.split(".")[:-1]
                    pkg = pkg[: len(pkg) - (child.level - 1)]
                    base = ".".join(pkg + ([base] if base else []))
                names = tuple(a.name for a in child.names)
                for n in names:
                    if f"{base}.{n}" in MODULES:  # `from pkg import submodule`
                        out.append((f"{base}.{n}", ()))
                rest = tuple(n for n in names if f"{base}.{n}" not in MODULES)
                if rest:
                    out.append((base, rest))
            visit(child)

    visit(tree)
    return out


def import_graph() -> tuple[dict[str, set[str]], list[str]]:
    """Edges between the package's modules, and the private-name imports found."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    private = []
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for target, names in _imports(tree, mod, path.name == "__init__.py"):
            if target not in MODULES or target == mod:
                continue
            graph[mod].add(target)
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    private.append(f"{mod} imports {target}.{n}")
    return graph, private


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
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

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_no_import_cycle():
    graph, _ = import_graph()
    assert cycles(graph) == []


def test_no_private_name_imported_from_another_module():
    _, private = import_graph()
    assert private == []


def test_the_checks_see_a_cycle_and_a_private_import():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
    tree = ast.parse("from cmcfit.api import _trial\nif TYPE_CHECKING:\n    import cmcfit.x\n")
    assert _imports(tree, "cmcfit.m", False) == [("cmcfit.api", ("_trial",))]


@pytest.mark.parametrize("module", ["cmcfit.cli", "cmcfit.api"])
def test_graph_reads_the_package(module):
    graph, _ = import_graph()
    assert graph[module]


def command_body_lines() -> dict[str, int]:
    """Lines of each command's body (docstring included) in the ``cmcfit.cli`` package."""
    out = {}
    for path in sorted((PACKAGE / "cli").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and any(
                    "command" in ast.unparse(d) for d in node.decorator_list):
                out[f"{path.stem}.{node.name}"] = node.end_lineno - node.body[0].lineno + 1
    return out


def test_every_command_is_thin():
    lines = command_body_lines()
    assert len(lines) == 12  # eleven commands and warmup
    assert max(lines.values()) <= 40, lines
