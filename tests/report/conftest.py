"""Fixtures of the report tests: a run written with its figures, the results tree of
`folders.build_tree` (both built once per session), its index as JSON and its HTML report."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from .folders import Tree, build_tree, cli, fresh_run


@pytest.fixture(scope="session")
def plotted_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder of the real `formctl run` (the short settings of `folders`) with its three
    figures; tests copy it and never change it."""
    return fresh_run(tmp_path_factory.mktemp("plotted"))


@pytest.fixture(scope="session")
def tree(tmp_path_factory: pytest.TempPathFactory, plotted_run: Path) -> Tree:
    return build_tree(tmp_path_factory.mktemp("results"), plotted_run)


@pytest.fixture(scope="session")
def index(tree: Tree) -> dict[str, Any]:
    out = cli("report", str(tree.root), "--json").stdout
    return json.loads(out)


@pytest.fixture(scope="session")
def html_report(tree: Tree, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("report")
    cli("report", str(tree.root), "--format", "html", "--out", str(out))
    return out, (out / "index.html").read_text(encoding="utf-8")
