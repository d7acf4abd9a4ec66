"""Copies of figures and files sized for the report, in its two modes.

* linked (``formctl report --linked``, the default): each figure as a thumbnail
  (`thumbnail`: `THUMB_WIDTH` pixels wide, its text legible, about a fifth of the figure's
  bytes) linked to the full-size PNG in its run folder; data files up to `EMBED_BYTES`
  (summary.json, scenario.yaml, metrics.csv: a few kB) embedded, so those open from a copy of
  the page anywhere; larger files (timeseries.csv, the full figures) linked by their absolute
  ``file://`` URL (`file_url`): a relative link broke as soon as the page moved, an absolute one
  keeps working from a copy of the page on the same machine or wherever the results folder is
  mounted at the same path. A figure the report drew itself (of a run written with
  ``--no-plots``) is a thumbnail too, linked to its PNG in the report's folder. A report of 200
  runs stays a page that opens at once (about 60 kB a run). The page says so (`LINK_NOTE`).
* self-contained (``--self-contained``): one file that needs no other, to mail or attach: each
  figure embedded once, `FULL_WIDTH` pixels wide and shown at the page's width (no link to
  click); small data files embedded as in the linked mode; larger ones named, with their size
  and folder, not linked (`SELF_CONTAINED_NOTE`). A full-size PNG a figure (about 0.6 MB a
  run) would make a page of 16 runs 12 MB; at `FULL_WIDTH` it is about 0.15 MB a run.

Thumbnails are drawn with Pillow (a dependency of matplotlib), deterministically: the same
figure gives the same bytes. They are lossy WebP (`THUMB_QUALITY`), which every current browser
shows: a 32-colour PNG of a figure was larger (18 kB a run against 11 kB) and lost its colours
(the red and blue lines turned grey-green); and fewer bytes are what a page of 600 thumbnails
costs to open.
"""

from __future__ import annotations

import functools
import io
from pathlib import Path

from formctl.report.doc import Figure
from formctl.report.sections.drawn import kept

#: Width of an embedded thumbnail [px], shown at that width: a run figure is 1350 px wide (9 in
#: at 150 dpi), so its 10 pt tick labels are set at 9.9 px, its 8 pt legends at 7.9 px.
THUMB_WIDTH = 640
#: Width of a figure embedded in a self-contained page [px]: the width of the page's column.
FULL_WIDTH = 960
#: WebP quality of a thumbnail (0-100; 75: lines and colours as drawn, text blurred as at any
#: thumbnail size).
THUMB_QUALITY = 75
#: libwebp's effort (0-6), its default: the same quality; on the three figures of a column3 run
#: 20 ms a thumbnail and 2.5 % more bytes than at 6, which took 41 ms (a report of 200 runs
#: makes 600 thumbnails).
THUMB_METHOD = 4
#: Files up to this size are embedded in the HTML [bytes].
EMBED_BYTES = 256 * 1024
#: How the page explains its links, in each mode.
LINK_NOTE = (
    "Linked page (formctl report --linked): figures show as thumbnails, click one for the "
    f"full-size figure in its folder. Data files up to {EMBED_BYTES // 1024} kB are embedded in "
    "this page (they download from any copy of it); larger ones link to their results folder "
    "by absolute file:// path, so they open wherever that folder is reachable at the same "
    "path. For one file that opens anywhere: formctl report --self-contained."
)
SELF_CONTAINED_NOTE = (
    "Self-contained page (formctl report --self-contained): every figure and every data file "
    f"up to {EMBED_BYTES // 1024} kB is embedded, so this one file opens anywhere, alone; larger "
    "files are named with their folder, not linked."
)

_MIME = {".json": "application/json", ".yaml": "text/yaml", ".csv": "text/csv"}


def thumbnail(png: bytes, width: int = THUMB_WIDTH) -> bytes:
    """``png`` scaled down to ``width`` pixels (aspect kept), as WebP; unchanged if narrower.
    Made once per report folder (`formctl.report.sections.drawn.Kept`) for the report being
    built, else made here: about 34 ms of CPU a run figure."""
    store = kept()
    return _scaled(png, width) if store is None else store.thumbnail(png, width, _scaled)


@functools.lru_cache(maxsize=64)
def _scaled(png: bytes, width: int) -> bytes:
    """`thumbnail` made (remembered for the same bytes: copies of a run folder share their
    figures)."""
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        if im.width <= width:
            return png
        height = max(1, round(im.height * width / im.width))
        small = im.convert("RGB").resize((width, height), Image.Resampling.LANCZOS)
        out = io.BytesIO()
        small.save(out, format="WEBP", quality=THUMB_QUALITY, method=THUMB_METHOD)
        return out.getvalue()


def file_url(path: Path) -> str:
    """The absolute ``file://`` URL of ``path``."""
    return path.resolve().as_uri()


def embeddable(path: Path) -> tuple[bytes, str] | None:
    """(bytes, MIME type) of a file small enough to embed, else None."""
    try:
        if path.stat().st_size > EMBED_BYTES:
            return None
        return path.read_bytes(), _MIME.get(path.suffix, "text/plain")
    except OSError:
        return None


def figure(
    name: str, png: bytes, caption: str, file: Path | None, linked: bool, key: str = ""
) -> Figure:
    """A figure of the report: in a linked page a `thumbnail` linked to ``file`` (the PNG in
    its folder; None: a figure the report drew, whose PNG the report writes beside its page,
    with ``key``: `formctl.report.sections.drawn`); in a self-contained page embedded
    `FULL_WIDTH` pixels wide, with no link."""
    if not linked:
        return Figure(name, png, caption, thumbnail(png, FULL_WIDTH))
    if file is None:
        return Figure(name, png, caption, thumbnail(png), drawn=True, key=key)
    return Figure(name, png, caption, thumbnail(png), file_url(file))
