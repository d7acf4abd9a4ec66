"""Figures the report draws itself, and the thumbnails of a linked page, made once per report
folder.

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
file, an unreadable manifest — draws the figure anew.

The thumbnails a linked page embeds (`formctl.report.sections.thumbs`, about 34 ms of CPU a
run figure, three a run) are kept the same way in `THUMBNAILS`, named by their figure's SHA-256
and width, each with its own SHA-256 in the manifest: a report of 200 runs makes its 600 once,
not each time it is rebuilt. A self-contained page writes no figure beside it, and keeps none.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextvars import ContextVar
from pathlib import Path
from typing import Any

from formctl.report.read.entries import RunEntry

#: The report's folder of figures beside its page (and its Markdown).
FIGURES = "figures"
#: In `FIGURES`: the keys of the figures the report drew and the hashes of its thumbnails.
MANIFEST = ".drawn.json"
#: In `FIGURES`: the thumbnails the report made, named by their figure's hash and width.
THUMBNAILS = ".thumbnails"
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
    """What the reports before kept in ``folder`` (the report's `FIGURES`, its `MANIFEST`):
    the figures they drew, by file name (`drawn`), and the thumbnails they made, by the
    figure's bytes and the width (`thumbnail`); and the thumbnails this report uses
    (``thumbnails``: file name in `THUMBNAILS` → bytes), for its writer to keep in turn."""

    def __init__(self, folder: Path):
        self.folder = folder
        try:
            doc = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            doc = {}
        doc = doc if isinstance(doc, dict) else {}
        self._drawn: dict[str, Any] = _mapping(doc.get("drawn"))
        self._thumbs: dict[str, Any] = _mapping(doc.get("thumbnails"))
        self.thumbnails: dict[str, bytes] = {}

    def _file(self, name: str, sha: object) -> bytes | None:
        try:
            data = (self.folder / name).read_bytes()
        except OSError:
            return None
        return data if hashlib.sha256(data).hexdigest() == sha else None

    def drawn(self, file: str, key: str) -> bytes | None:
        """The PNG kept as ``file`` if it was drawn from ``key`` and is as it was written."""
        entry = self._drawn.get(file)
        if not isinstance(entry, dict) or entry.get("key") != key:
            return None
        return self._file(file, entry.get("sha256"))

    def thumbnail(self, png: bytes, width: int, make: Callable[[bytes, int], bytes]) -> bytes:
        """The thumbnail of ``png`` at ``width`` [px]: kept, as it was written, else
        ``make(png, width)``; either way one this report keeps (the figure itself when it is
        no wider: not a thumbnail, nothing kept)."""
        name = f"{hashlib.sha256(png).hexdigest()[:32]}-{width}.webp"
        thumb = self.thumbnails.get(name)
        if thumb is None and name in self._thumbs:
            thumb = self._file(f"{THUMBNAILS}/{name}", self._thumbs[name])
        if thumb is None:
            thumb = make(png, width)
            if thumb == png:
                return png
        self.thumbnails[name] = thumb
        return thumb


def _mapping(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


_KEPT: ContextVar[Kept | None] = ContextVar("formctl_report_kept", default=None)


def kept() -> Kept | None:
    """The `Kept` of the report being built (`keeping`), else None."""
    return _KEPT.get()


def kept_in(out_dir: Path) -> Kept:
    """The `Kept` of the report being built, else what the report folder ``out_dir`` keeps."""
    return _KEPT.get() or Kept(out_dir / FIGURES)


@contextlib.contextmanager
def keeping(store: Kept | None) -> Iterator[Kept | None]:
    """Build a report with ``store``: its thumbnails and drawn figures come from it first."""
    token = _KEPT.set(store)
    try:
        yield store
    finally:
        _KEPT.reset(token)


def manifest(drawn: Iterable[tuple[str, str, bytes]], thumbnails: dict[str, bytes]) -> str:
    """`MANIFEST`'s text: the (file name, key, PNG) of the figures the report drew, and the
    thumbnails it made (file name in `THUMBNAILS` → bytes)."""
    sha = hashlib.sha256
    doc = {
        "drawn": {
            file: {"key": key, "sha256": sha(png).hexdigest()} for file, key, png in sorted(drawn)
        },
        "thumbnails": {name: sha(data).hexdigest() for name, data in sorted(thumbnails.items())},
    }
    return json.dumps(doc, indent=1, sort_keys=True) + "\n"
