"""``sweep.yaml`` written a piece at a time: a grid of 10⁶ values without 10⁶ YAML nodes.

PyYAML's ``safe_dump`` turns a document into a graph of nodes before it writes a byte, about
340 bytes a value: the sweep.yaml of a 10⁶-point sweep (`formctl.sweep.spec.SweepSpec.document`,
which lists every value of the grid) cost 340 MB at the start of the sweep, more than its plan.
`yaml_pieces` gives the same text (tests/sweep/test_document.py holds them equal) with the long
axes of plain numbers dumped `CHUNK` values at a time, each at the indentation safe_dump gives
it, by libyaml's emitter where PyYAML has it: for numbers, booleans and nulls it writes
PyYAML's very text, five times faster (a 20,000-value sweep.yaml took 1 s in pure Python).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import yaml

from formctl.results.store import ResultFolder

#: Values of one axis dumped at a time.
CHUNK = 10_000
#: Axes of plain values longer than this are dumped apart from the document, by `_DUMPER`.
LONG = 64
#: libyaml's emitter where PyYAML was built with it, else PyYAML's own (the same text).
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _plain(values: list[Any]) -> bool:
    """Numbers, booleans and nulls only: items whose YAML text does not depend on where they
    sit (no line folding at the page width)."""
    return all(v is None or type(v) in (int, float, bool) for v in values)


def yaml_pieces(doc: dict[str, Any]) -> Iterator[str]:
    """The text of ``yaml.safe_dump(doc, sort_keys=False)``, in pieces."""
    grid = doc.get("grid")
    if not isinstance(grid, dict):
        grid = {}
    long = {k: v for k, v in grid.items() if isinstance(v, list) and len(v) > LONG}
    long = {k: v for k, v in long.items() if _plain(v)}
    if not long:
        yield yaml.safe_dump(doc, sort_keys=False)
        return
    marks = {k: f"formctl-grid-values-{i}" for i, k in enumerate(long)}
    head = dict(doc)
    head["grid"] = {k: marks.get(k, v) for k, v in grid.items()}
    rest = yaml.safe_dump(head, sort_keys=False)
    for key, mark in marks.items():
        before, found, rest = rest.partition(f" {mark}\n")
        if not found:  # the placeholder was written otherwise: dump the whole document
            yield yaml.safe_dump(doc, sort_keys=False)
            return
        line = before.rsplit("\n", 1)[-1]  # "  controller.mu:", the key's line
        indent = " " * (len(line) - len(line.lstrip(" ")))
        yield before + "\n"
        values = long[key]
        for a in range(0, len(values), CHUNK):
            text = yaml.dump(values[a : a + CHUNK], Dumper=_DUMPER)
            yield "".join(indent + item for item in text.splitlines(keepends=True))
    yield rest


def write_document(folder: ResultFolder, name: str, doc: dict[str, Any]) -> None:
    """``doc`` as YAML into the folder's file ``name``, atomically, a piece at a time."""

    def write(f: Any) -> None:
        for piece in yaml_pieces(doc):
            f.write(piece.encode())

    folder.write_stream(name, write)
