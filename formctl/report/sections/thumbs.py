"""Small copies of figures and files for a report that stays small and works when copied.

A report of 200 runs that embedded every figure at full size grew by about 0.6 MB a run. The
HTML embeds instead a thumbnail of each figure (`thumbnail`: `THUMB_WIDTH` pixels wide, about
a tenth of the bytes) linked to the full-size PNG in its run folder, and embeds data files up
to `EMBED_BYTES` (summary.json, scenario.yaml, metrics.csv: a few kB), so those open from a
copy of the page anywhere. Larger files (timeseries.csv, the full figures) are linked by their
absolute ``file://`` URL (`file_url`): a relative link broke as soon as the page moved, an
absolute one keeps working from a copy of the page on the same machine or wherever the results
folder is mounted at the same path. The page says so (`LINK_NOTE`).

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

#: Width of an embedded thumbnail [px] (a run figure is about 990 px wide).
THUMB_WIDTH = 200
#: WebP quality of a thumbnail (0-100; 75: lines and colours as drawn, text blurred as at any
#: thumbnail size).
THUMB_QUALITY = 75
#: Files up to this size are embedded in the HTML [bytes].
EMBED_BYTES = 256 * 1024
#: How the page explains its links.
LINK_NOTE = (
    f"Figures show as thumbnails: click one for the full-size figure in its folder. Data files "
    f"up to {EMBED_BYTES // 1024} kB are embedded in this page (they download from any copy of "
    "it); larger ones link to their results folder by absolute file:// path, so they open "
    "wherever that folder is reachable at the same path."
)

_MIME = {".json": "application/json", ".yaml": "text/yaml", ".csv": "text/csv"}


@functools.lru_cache(maxsize=64)
def thumbnail(png: bytes, width: int = THUMB_WIDTH) -> bytes:
    """``png`` scaled down to ``width`` pixels (aspect kept), as WebP; unchanged if narrower.
    (Remembered for the same bytes: copies of a run folder share their figures.)"""
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        if im.width <= width:
            return png
        height = max(1, round(im.height * width / im.width))
        small = im.convert("RGB").resize((width, height), Image.Resampling.LANCZOS)
        out = io.BytesIO()
        small.save(out, format="WEBP", quality=THUMB_QUALITY, method=6)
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
