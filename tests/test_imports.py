"""Every formctl module imports in a fresh interpreter, and the module-level import graph inside
formctl has no cycle.

The graph is read from the source (`ast`): an edge a → b for each ``import b`` or
``from b import name`` that runs when a is imported — top-level statements, class bodies and
``if``/``try``/``with`` blocks at module level, but not function bodies (imports done on demand,
to keep heavy stacks out of a command that does not need them) and not ``if TYPE_CHECKING:``
blocks. ``from pkg import mod`` is an edge to ``pkg`` and to ``pkg.mod``. Parent packages run
too when a submodule is imported; they are not edges here (the package ``__init__`` files of
formctl import their own children at most).
"""

from __future__ import annotations

import ast
import functools
import graphlib
import json
import subprocess
import sys
from pathlib import Path

import formctl

ROOT = Path(formctl.__file__).parent


def _module_name(path: Path) -> str:
    parts = ["formctl", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_time_statements(body: list[ast.stmt]) -> list[ast.stmt]:
    """The statements of ``body`` that run on import, blocks flattened."""
    out: list[ast.stmt] = []
    for node in body:
        out.append(node)
        if isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                out += _import_time_statements(node.body)
            out += _import_time_statements(node.orelse)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody):
                out += _import_time_statements(block)
            for handler in node.handlers:
                out += _import_time_statements(handler.body)
        elif isinstance(node, ast.With | ast.ClassDef):
            out += _import_time_statements(node.body)
    return out


@functools.cache
def _imports_of(name: str) -> frozenset[str]:
    """formctl modules that importing ``name`` imports directly (module level)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in _import_time_statements(ast.parse(path.read_text(encoding="utf-8")).body):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return frozenset(m for m in found if m in MODULES and m != name)


def imports_of(name: str) -> set[str]:
    """formctl modules that importing ``name`` imports directly (module level); each source is
    read once."""
    return set(_imports_of(name))


def graph() -> dict[str, set[str]]:
    return {name: imports_of(name) for name in MODULES}


def test_the_graph_sees_the_package():
    g = graph()
    assert len(MODULES) > 40
    assert "formctl.sweep.spec" in g["formctl.sweep.analysis"]
    assert "formctl.sweep.run" not in g["formctl.sweep.analysis"]
    assert "formctl.kernels" in g["formctl.loop.fused"]  # `from formctl import kernels`
    # Imports inside functions are not edges: the runner's warm-up loads scenarios on demand,
    # formctl.cli imports its command modules in main() (after installing its signal handlers).
    assert "formctl.differentiator" not in g["formctl.loop.runner"]
    assert "formctl.cli.sweep" not in g["formctl.cli"]


def test_module_level_imports_have_no_cycle():
    try:
        order = list(graphlib.TopologicalSorter(graph()).static_order())
    except graphlib.CycleError as exc:
        raise AssertionError(f"import cycle: {' → '.join(exc.args[1])}") from None
    assert sorted(order) == sorted(MODULES)


def test_a_cycle_would_be_found():
    g = graph()
    g["formctl.scenario"].add("formctl.sweep.run")  # scenario → … → sweep.run → … → scenario
    try:
        list(graphlib.TopologicalSorter(g).static_order())
    except graphlib.CycleError:
        return
    raise AssertionError("the cycle went unnoticed")


def test_every_module_imports_in_a_fresh_interpreter():
    code = (
        "import importlib, json, sys\n"
        "failed = {}\n"
        "for name in json.loads(sys.argv[1]):\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as exc:\n"
        "        failed[name] = f'{type(exc).__name__}: {exc}'\n"
        "print(json.dumps(failed))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code, json.dumps(sorted(MODULES))],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1]) == {}
