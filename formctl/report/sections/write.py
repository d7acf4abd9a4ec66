"""Writing a report folder: the HTML page and/or the Markdown with its PNGs, atomically,
through `formctl.results.store.ResultFolder`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from urllib.parse import quote

from formctl.errors import InputError, RunError
from formctl.report.doc import Block, figures_of, to_html, to_markdown
from formctl.report.read.scan import REPORT_MARKER
from formctl.report.sections.drawn import MANIFEST, THUMBNAILS, Kept, manifest
from formctl.results.store import ResultFolder


def write_outputs(
    blocks: Sequence[Block],
    out_dir: Path,
    title: str,
    html_name: str,
    md_name: str,
    figdir: str,
    formats: Sequence[str],
    self_contained: bool = False,
    store: Kept | None = None,
) -> list[Path]:
    """Write ``html_name`` (``self_contained``: a page that refers to no other file,
    `formctl.report.doc.to_html`) and/or ``md_name`` with its PNGs in ``figdir/``,
    each atomically; figures of an earlier report no longer referenced are removed — only in a
    folder that already held formctl's `REPORT_MARKER`, never in one it did not write. A linked
    page's figures drawn by the report (``Figure.drawn``) are written in ``figdir/`` too, their
    thumbnails linked to them, and what each was drawn from in its `MANIFEST`
    (`formctl.report.sections.drawn`: the next report shows them without drawing them again);
    with ``store``, the thumbnails the report used are kept in ``figdir/`` as well. The HTML is
    written last. Returns the written paths (documents first)."""
    try:
        ours = (out_dir / REPORT_MARKER).is_file()
        folder = ResultFolder.fixed(out_dir)
        folder.write_text(REPORT_MARKER, "written by formctl report; skipped when scanning\n")
        written: list[Path] = []
        figs = figures_of(blocks)
        beside = [f for f in figs if f.drawn]  # drawn by the report: a linked page's only
        if "md" in formats:
            for f in figs:
                folder.write_bytes(f"{figdir}/{f.name}", f.png)
            if ours:
                folder.remove_except(figdir, {f.name for f in figs} | {MANIFEST})
            written.append(folder.write_text(md_name, to_markdown(blocks, figdir)))
        if "html" in formats:
            for f in beside:
                if "md" not in formats:
                    folder.write_bytes(f"{figdir}/{f.name}", f.png)
                f.href = f"{quote(figdir)}/{quote(f.name)}"
        thumbs = store.thumbnails if store is not None else {}
        for name, data in thumbs.items():
            folder.write_bytes(f"{figdir}/{THUMBNAILS}/{name}", data)
        if ours and store is not None:
            folder.remove_except(f"{figdir}/{THUMBNAILS}", set(thumbs))
        drawn = [(f.name, f.key, f.png) for f in beside if f.key]
        if drawn or thumbs:  # what each was drawn from, and the thumbnails, for the next report
            folder.write_text(f"{figdir}/{MANIFEST}", manifest(drawn, thumbs))
        if "html" in formats:
            page = to_html(title, blocks, self_contained)
            written.insert(0, folder.write_text(html_name, page))
        return written
    except OSError as exc:
        raise RunError(f"{out_dir}: cannot write the report: {exc.strerror or exc}") from None


def check_target(out_dir: Path, force: bool) -> None:
    """Refuse (InputError) a report folder that exists, holds files, and was not written by
    `formctl report` (no `REPORT_MARKER`), unless ``force``: a report never writes over files
    it may not own. With ``force`` it writes its own names there and removes nothing."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: exists and is not a folder")
    if force or not out_dir.is_dir() or (out_dir / REPORT_MARKER).is_file():
        return
    if any(out_dir.iterdir()):
        raise InputError(
            f"--out {out_dir}: a folder that formctl report did not write; choose an empty or "
            "new folder, or pass --force to write the report's files there"
        )
