"""Figures the report draws itself, drawn once per report folder.

A run written with ``--no-plots`` gets its three figures drawn by the report from its
``timeseries.csv`` (`formctl.report.sections.run`), about 0.3 s of CPU a figure, and a sweep
without ``sweep.png`` its plot from ``points.csv`` (`formctl.report.sections.sweep`); a linked
page or a Markdown report writes them in its `FIGURES` folder
(`formctl.report.sections.write`). Beside them, `MANIFEST` records each one's *key*: SHA-256
over what it was drawn from — the bytes of the folder's files it read (a run's
``timeseries.csv`` and ``scenario.yaml``, a sweep's ``points.csv``), what else the drawing
reads (criteria, spacing, settle time, names, the metric), the style and width in force, and
the versions of formctl and matplotlib — and the SHA-256 of the PNG written. A later report into
the same folder shows the PNG of a figure whose key is unchanged and whose file still holds
those bytes, instead of drawing it again: the bytes a draw would give, since drawing is
deterministic (tests/report/test_drawn.py holds a report from the kept figures byte-identical
to one drawn afresh). Anything else — another input, another version, an edited or missing
file, an unreadable manifest — draws the figure anew. A self-contained page writes no figure
beside it, and keeps none.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from formctl.report.read.entries import RunEntry

#: The report's folder of figures beside its page (and its Markdown).
FIGURES = "figures"
#: The keys of the figures the report drew, in `FIGURES`: {file name: {key, sha256}}.
MANIFEST = ".drawn.json"
#: Read in blocks of this many bytes when a run's files are hashed.
_BLOCK = 1 << 20


def drawn_key(folder: Path, files: Sequence[str], inputs: dict[str, Any]) -> str:
    """The key of a figure drawn from ``files`` of ``folder`` and ``inputs`` (JSON-able), in
    the style in force (hex SHA-256)."""
    import matplotlib

    from formctl import __version__
    from formctl.figures.style import current

    style = current()
    head = {
        "inputs": inputs,
        "style": [style.name, style.width],
        "versions": [__version__, matplotlib.__version__],
    }
    h = hashlib.sha256(json.dumps(head, sort_keys=True, default=str).encode())
    for file in files:
        h.update(b"\0" + file.encode() + b"\0")
        try:
            with open(folder / file, "rb") as f:
                for block in iter(lambda: f.read(_BLOCK), b""):
                    h.update(block)
        except OSError:
            h.update(b"(unreadable)")
    return h.hexdigest()


def run_key(e: RunEntry, name: str) -> str:
    """The key of figure ``name`` of run ``e``, drawn from its timeseries.csv."""
    inputs = {
        "figure": name,
        "scenario": e.scenario,
        "criteria": e.criteria,
        "spacing": e.params.get("spacing"),
        "settle": e.params.get("settle"),
    }
    return drawn_key(e.path, ("timeseries.csv", "scenario.yaml"), inputs)


class Kept:
    """The figures an earlier report kept in ``folder`` (its `FIGURES`), by file name."""

    def __init__(self, folder: Path):
        self.folder = folder
        try:
            doc = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            doc = {}
        self._entries: dict[str, Any] = doc if isinstance(doc, dict) else {}

    def get(self, file: str, key: str) -> bytes | None:
        """The PNG kept as ``file`` if it was drawn from ``key`` and is as it was written."""
        entry = self._entries.get(file)
        if not isinstance(entry, dict) or entry.get("key") != key:
            return None
        try:
            png = (self.folder / file).read_bytes()
        except OSError:
            return None
        return png if hashlib.sha256(png).hexdigest() == entry.get("sha256") else None


def manifest(figures: Iterable[tuple[str, str, bytes]]) -> str:
    """`MANIFEST`'s text for the (file name, key, PNG) of the figures the report drew."""
    doc = {
        file: {"key": key, "sha256": hashlib.sha256(png).hexdigest()}
        for file, key, png in sorted(figures)
    }
    return json.dumps(doc, indent=1, sort_keys=True) + "\n"
