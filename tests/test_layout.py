"""The package's layout holds: small modules, the scenario as one package, no import cycle.

* Every module under ``formctl/`` is at most `MAX_LINES` lines, except the compiled kernels
  (`formctl.kernels`: one file, as numba's cache sees one file).
* The scenario is the package ``formctl/scenario/``: no flat ``formctl/scenario_*.py`` beside it.
* No two formctl modules import each other, directly or through others. The graph has an edge
  for every ``import formctl…`` and ``from formctl… import …`` (relative ones resolved) at module
  level and inside functions alike: an import inside a function still runs, only later. Imports
  under ``if TYPE_CHECKING:`` are left out (they never run).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "formctl"
#: Most lines a module may have.
MAX_LINES = 400
#: Modules exempt from `MAX_LINES`, relative to the package.
LONG_MODULES = {"kernels.py"}


def modules(package: Path = PACKAGE) -> dict[str, Path]:
    """Every module of ``package`` by dotted name (a package by its own name)."""
    found = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


#: The fields of a node that hold statements (an import is a statement: expressions hold none).
_BODIES = ("body", "orelse", "finalbody", "handlers", "cases")


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """The import statements anywhere in ``tree`` but under ``if TYPE_CHECKING:``."""
    found: list[ast.Import | ast.ImportFrom] = []
    todo = [tree]
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
            continue
        if isinstance(node, ast.If) and _is_type_checking(node):
            todo.extend(node.orelse)
            continue
        for field in _BODIES:  # the blocks of functions, classes, if/for/while/with/try/match
            todo.extend(getattr(node, field, ()))
    return found


def imports_of(name: str, known: dict[str, Path]) -> set[str]:
    """The formctl modules that module ``name`` imports, at any depth of its code."""
    path = known[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in _imports(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
            continue
        base = node.module or ""
        if node.level:
            anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
            base = ".".join([*anchor, *([base] if base else [])])
        for a in node.names:
            sub = f"{base}.{a.name}"
            found.add(sub if sub in known else base)  # a submodule, else a name of ``base``
    return {m for m in found if m in known and m != name}


def graph(known: dict[str, Path]) -> dict[str, set[str]]:
    return {name: imports_of(name, known) for name in known}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, written
    iteratively), each sorted, in sorted order: every set of modules that import each other."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(g):
        if root in index:
            continue
        work = [(root, iter(sorted(g[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, edges = work[-1]
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(g[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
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
    return sorted(found)


def too_long(package: Path = PACKAGE) -> dict[str, int]:
    """Modules over `MAX_LINES` lines (but `LONG_MODULES`): path → lines."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).as_posix()
        lines = len(path.read_text(encoding="utf-8").splitlines())
        if lines > MAX_LINES and rel not in LONG_MODULES:
            out[rel] = lines
    return out


# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def formctl_graph() -> tuple[dict[str, Path], dict[str, set[str]]]:
    """formctl's modules and their import graph, read once for the tests that only read them."""
    known = modules()
    return known, graph(known)


def test_every_module_is_at_most_400_lines_but_the_kernels():
    assert too_long() == {}


def test_a_module_over_400_lines_is_found(tmp_path):
    pkg = tmp_path / "formctl"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "kernels.py").write_text("x = 1\n" * 1000)
    (pkg / "sub" / "fits.py").write_text("x = 1\n" * MAX_LINES)
    (pkg / "sub" / "grown.py").write_text("x = 1\n" * (MAX_LINES + 1))
    assert too_long(pkg) == {"sub/grown.py": MAX_LINES + 1}


def test_the_scenario_is_one_package():
    assert (PACKAGE / "scenario" / "__init__.py").is_file()
    assert sorted(p.name for p in PACKAGE.glob("scenario_*.py")) == []
    assert not (PACKAGE / "scenario.py").exists()


def test_the_graph_sees_imports_at_every_depth(formctl_graph):
    known, g = formctl_graph
    assert len(known) > 100
    # module level, a name of a package: the package's __init__
    assert "formctl.scenario" in g["formctl.sweep.spec"]
    # module level, `from formctl import kernels`: the submodule
    assert "formctl.kernels" in g["formctl.loop.fused"]
    # inside a function
    assert "formctl.differentiator" in g["formctl.loop.runner"]
    # a package's __init__ importing its own submodules
    assert {"formctl.scenario.model", "formctl.scenario.overrides"} <= g["formctl.scenario"]


def test_relative_imports_resolve(tmp_path):
    pkg = tmp_path / "formctl"
    (pkg / "a").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("from . import b\n")
    (pkg / "a" / "b.py").write_text("def f():\n    from ..c import g\n")
    (pkg / "c.py").write_text("from .a.b import f\nfrom typing import TYPE_CHECKING\n"
                              "if TYPE_CHECKING:\n    from formctl import a\n")  # fmt: skip
    known = modules(pkg)
    g = graph(known)
    assert g["formctl.a"] == {"formctl.a.b"}
    assert g["formctl.a.b"] == {"formctl.c"}
    assert g["formctl.c"] == {"formctl.a.b"}  # the TYPE_CHECKING import is not an edge
    assert cycles(g) == [["formctl.a.b", "formctl.c"]]


def test_no_import_cycle_among_formctl_modules(formctl_graph):
    found = [c for c in cycles(formctl_graph[1])]
    assert found == [], "modules that import each other: " + "; ".join(", ".join(c) for c in found)


def test_a_cycle_through_three_modules_is_reported_by_its_modules(formctl_graph):
    g = dict(formctl_graph[1])  # a copy: the edge added below stays in this test
    g["formctl.kinematics"] = {*g["formctl.kinematics"], "formctl.sweep.run"}
    found = [c for c in cycles(g)]
    assert found and all("formctl.kinematics" in c for c in found)
    (cycle,) = found
    assert {"formctl.kinematics", "formctl.sweep.run"} <= set(cycle)
