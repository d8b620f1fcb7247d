"""House rules read from the code's AST: no import circle (DESIGN.md: "no two modules import
each other, lazily or not").

Every ``import`` counts, at a module's top or inside a function (a lazy import is still a
dependency); only those under ``if TYPE_CHECKING:`` do not, since they never run. Issue 29's
goal holds: no circle anywhere among the modules of ``study/`` and ``analysis/`` (``CHECKED``
names the whole trees and, so a failure says where, the rooms within them), and no function
in them over 80 lines (``SHORT``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TREES = ("study", "analysis")
CHECKED = ("study", "study.game", "study.store", "study.session", "study.definition", "analysis")


def modules() -> dict[str, Path]:
    """Every module of ``TREES`` by dotted name (a package by its ``__init__``)."""
    found = {}
    for tree in TREES:
        for path in sorted((ROOT / tree).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")
    )


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """The import statements of ``tree`` at any depth, leaving out ``if TYPE_CHECKING:`` blocks."""
    found, todo = [], [tree]
    while todo:
        node = todo.pop()
        if _type_checking(node):
            todo.extend(node.orelse)
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        todo.extend(ast.iter_child_nodes(node))
    return found


def import_graph() -> dict[str, set[str]]:
    """Each module's imports of other modules of ``TREES``."""
    known = modules()
    graph: dict[str, set[str]] = {name: set() for name in known}
    for name, path in known.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _imports(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [base] + [f"{base}.{alias.name}" for alias in node.names]
            graph[name].update(t for t in targets if t in known and t != name)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected sets of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            group = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                group.append(top)
                if top == node:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(found)


def within(graph: dict[str, set[str]], package: str) -> dict[str, set[str]]:
    """The part of ``graph`` among the modules of ``package``."""
    inside = {n for n in graph if n == package or n.startswith(package + ".")}
    return {n: graph[n] & inside for n in inside}


def test_the_scan_finds_a_circle_through_a_lazy_import():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert circles(graph) == [["a", "b", "c"]]
    tree = ast.parse("import x\ndef f():\n    from y import z\nif TYPE_CHECKING:\n    import t\n")
    assert sorted(ast.unparse(n) for n in _imports(tree)) == ["from y import z", "import x"]


@pytest.mark.parametrize("package", CHECKED)
def test_no_import_circle_within(package: str):
    found = circles(within(import_graph(), package))
    assert not found, f"import circles in {package} (lazy imports count): {found}"


# Issue 29: no function over 80 lines (one screen), anywhere in the two trees.
SHORT = TREES
MAX_LINES = 80


def long_functions(folder: str) -> list[str]:
    """``path:name (lines)`` of every function in ``folder`` longer than ``MAX_LINES``."""
    found = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_LINES:
                    found.append(f"{path.relative_to(ROOT)}:{node.name} ({lines})")
    return found


@pytest.mark.parametrize("folder", SHORT)
def test_no_function_over_80_lines_in(folder: str):
    assert not long_functions(folder), f"functions over {MAX_LINES} lines: {long_functions(folder)}"
