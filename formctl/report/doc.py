"""A tiny document model for `formctl report`, rendered twice: HTML and Markdown.

The report's content is built once as a list of blocks (`Heading`, `Para`, `Table`, `Figure`,
`Code`, `Section`); `to_html` and `to_markdown` turn the same blocks into the two outputs, so the
two never drift apart.

* HTML: one file, inline CSS, every figure embedded as a ``data:`` URI (a `Figure` with a
  ``thumb`` embeds that copy, PNG or WebP, linked to the full-size file at ``href``), small
  data files embedded too (a `Link` with ``data``), no script. Self-contained
  (``to_html(..., self_contained=True)``) it refers to no other file — a link to one is
  written as its text, a linked thumbnail as the image alone — and opens offline, from an
  e-mail attachment or a USB stick; it reads the same with JavaScript disabled. Collapsible
  parts use ``<details>``. A page of hundreds of runs opens at once:
  thumbnails carry their size and load lazily (``loading="lazy"``, ``decoding="async"``), and
  each section is laid out only when it nears the screen (``content-visibility: auto``, its
  last size remembered; printing lays out all).
* Markdown (GitHub flavoured): pipe tables, figures as PNG files beside the ``.md``
  (``<figdir>/<name>``), explicit ``<a id>`` anchors so the index links work on GitHub too.

Inline content is a string, a `Link`, a `Badge` (a verdict such as PASS / FAIL / DIVERGED) or
`Mono` (code-formatted text); a cell or a paragraph is one inline item or a list of them.

Both outputs pass whole through `formctl.printable.printable`: a folder name or a scenario
description holding ESC, BEL or a bidirectional override is written as its visible escape
(``\\x1b``), never as the control character itself.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TypeAlias

from formctl.printable import printable


@dataclass(frozen=True)
class Link:
    """A link; with ``data`` the HTML embeds the file itself (a ``data:`` URI that downloads
    as ``text``), so the link works wherever the page is copied; Markdown links ``href``."""

    text: str
    href: str
    data: bytes | None = None
    mime: str = "text/plain"


@dataclass(frozen=True)
class Badge:
    """A verdict or state; ``kind`` picks its colour: pass, partial, fail, diverged,
    incomplete, bad, info."""

    text: str
    kind: str


@dataclass(frozen=True)
class Mono:
    text: str


Inline = str | Link | Badge | Mono
Content: TypeAlias = Inline | Sequence["Content"]


@dataclass
class Heading:
    level: int
    text: str
    anchor: str | None = None


@dataclass
class Para:
    content: Content
    kind: str = ""  # "" | "note" (a highlighted remark) | "muted"


@dataclass
class Table:
    header: list[str]
    rows: list[list[Content]]
    anchor: str | None = None
    numeric: set[int] = field(default_factory=set)  # column indices aligned right
    css: str = ""  # HTML class: "index" (compact), "facts" (first column as labels)


@dataclass
class Figure:
    """A PNG figure: ``name`` is its file name beside the Markdown; ``png`` its bytes. With
    ``thumb`` (a smaller PNG or WebP) the HTML shows that instead: linked to ``href`` (the
    full-size figure) when given, else at the page's width. ``drawn``: drawn by the report,
    no file of a results folder; a linked page's writer puts the PNG beside the page and
    sets ``href`` to it (`formctl.report.sections.write.write_outputs`), and records ``key``
    (what it was drawn from: `formctl.report.sections.drawn`)."""

    name: str
    png: bytes
    caption: str
    thumb: bytes | None = None
    href: str | None = None
    drawn: bool = False
    key: str = ""


@dataclass
class Code:
    text: str
    summary: str | None = None  # if given, collapsed under this summary


@dataclass
class Columns:
    """Groups of blocks side by side in HTML (wrapping on narrow screens), one after another
    in Markdown."""

    groups: list[list[Block]]

    @property
    def blocks(self) -> list[Block]:
        return [b for g in self.groups for b in g]


@dataclass
class Details:
    """Blocks collapsed under a summary line (``<details>``; opens without JavaScript)."""

    summary: str
    blocks: list[Block]


@dataclass
class Section:
    anchor: str
    blocks: list[Block]


Block = Heading | Para | Table | Figure | Code | Columns | Details | Section


def figures_of(blocks: Sequence[Block]) -> list[Figure]:
    """Every figure in the blocks, sections included, in document order."""
    out: list[Figure] = []
    for b in blocks:
        if isinstance(b, Figure):
            out.append(b)
        elif isinstance(b, Section | Columns | Details):
            out.extend(figures_of(b.blocks))
    return out


# ------------------------------------------------------------------------------------------
# HTML

CSS = """
:root { --fg:#1b1f24; --muted:#57606a; --line:#d0d7de; --head:#f6f8fa; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--fg);
       margin: 0 auto; padding: 24px 32px 64px; max-width: 1440px; }
h1 { font-size: 26px; margin: 0 0 4px; }
h2 { font-size: 21px; margin: 40px 0 8px; padding-bottom: 4px;
     border-bottom: 2px solid var(--line); }
h3 { font-size: 17px; margin: 28px 0 6px; }
h4 { font-size: 15px; margin: 18px 0 4px; }
p { margin: 6px 0; }
a { color: #0969da; text-decoration: none; } a:hover { text-decoration: underline; }
section { margin-top: 28px; } section + section { border-top: 1px solid var(--line); }
table { border-collapse: collapse; margin: 8px 0 14px; font-size: 13.5px; }
th, td { border: 1px solid var(--line); padding: 4px 8px; vertical-align: top; }
th { background: var(--head); text-align: left; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tbody tr:nth-child(even) td { background: #fbfcfd; }
.wide { overflow-x: auto; max-width: 100%; }
table.index { font-size: 12.5px; } table.index td, table.index th { padding: 3px 6px; }
table.index td { white-space: nowrap; }
table.index td:last-child { white-space: normal; min-width: 15em; }
table.loose td { white-space: normal; } table.loose td:nth-child(-n+2) { white-space: nowrap; }
table.index th { vertical-align: bottom; }
table.facts td:first-child { color: var(--muted); white-space: nowrap; }
.cols { display: flex; flex-wrap: wrap; gap: 0 28px; align-items: flex-start; }
.badge { display: inline-block; padding: 0 7px; border-radius: 10px; font-size: 12px;
         font-weight: 700; letter-spacing: .02em; white-space: nowrap; border: 1px solid; }
.b-pass { color: #116329; background: #dafbe1; border-color: #4ac26b; }
.b-fail { color: #a40e26; background: #ffebe9; border-color: #ff8182; }
.b-diverged { color: #8a4600; background: #fff1e5; border-color: #fb8f44; }
.b-incomplete { color: #4d2d00; background: #fff8c5; border-color: #d4a72c; }
.b-bad { color: #ffffff; background: #57606a; border-color: #424a53; }
.b-partial { color: #7d4e00; background: #fff8c5; border-color: #d4a72c; }
.b-info { color: #0550ae; background: #ddf4ff; border-color: #54aeff; }
p.note { background: #fff8c5; border-left: 4px solid #d4a72c; padding: 6px 10px; }
p.muted { color: var(--muted); }
figure { margin: 12px 0 18px; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); }
figure img.thumb { max-width: min(100%, 640px); }
figcaption { color: var(--muted); font-size: 13px; }
code, pre { font: 12.5px/1.4 ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; }
pre { background: var(--head); border: 1px solid var(--line); padding: 10px; overflow-x: auto; }
details { margin: 8px 0; } summary { cursor: pointer; color: #0969da; }
section { content-visibility: auto; contain-intrinsic-size: auto 1400px; }
@media print { a { color: inherit; } section { break-before: page; content-visibility: visible; } }
"""


def _inline_html(c: Content, alone: bool) -> str:
    """``alone``: for a self-contained page, where a link to anything but a place in the page
    or embedded data is written as its text."""
    if isinstance(c, str):
        return html.escape(c)
    if isinstance(c, Link):
        if c.data is not None:
            uri = f"data:{c.mime};base64,{base64.b64encode(c.data).decode('ascii')}"
            name = html.escape(c.text, quote=True)
            return f'<a href="{uri}" download="{name}">{html.escape(c.text)}</a>'
        if alone and not c.href.startswith("#"):
            return html.escape(c.text)
        return f'<a href="{html.escape(c.href, quote=True)}">{html.escape(c.text)}</a>'
    if isinstance(c, Badge):
        return f'<span class="badge b-{html.escape(c.kind)}">{html.escape(c.text)}</span>'
    if isinstance(c, Mono):
        return f"<code>{html.escape(c.text)}</code>"
    return "".join(_inline_html(x, alone) for x in c)


def _id(anchor: str | None) -> str:
    return f' id="{html.escape(anchor, quote=True)}"' if anchor else ""


def _mime(image: bytes) -> str:
    """``image/webp`` for WebP bytes (thumbnails), else ``image/png``."""
    return "image/webp" if image[:4] == b"RIFF" and image[8:12] == b"WEBP" else "image/png"


def _size(image: bytes) -> str:
    """`` width="W" height="H"`` of an image [px] (read by Pillow from its header), so that the
    page is laid out before any image is decoded; empty when unreadable."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(image)) as im:
            w, h = im.size
    except (UnidentifiedImageError, OSError, ValueError):
        return ""
    return f' width="{w}" height="{h}"'


def _block_html(b: Block, alone: bool) -> str:
    if isinstance(b, Heading):
        return f"<h{b.level}{_id(b.anchor)}>{html.escape(b.text)}</h{b.level}>"
    if isinstance(b, Para):
        cls = f' class="{b.kind}"' if b.kind else ""
        return f"<p{cls}>{_inline_html(b.content, alone)}</p>"
    if isinstance(b, Table):
        head = "".join(f"<th>{html.escape(h)}</th>" for h in b.header)
        num = ' class="num"'
        rows = []
        for row in b.rows:
            cells = "".join(
                f"<td{num if i in b.numeric else ''}>{_inline_html(c, alone)}</td>"
                for i, c in enumerate(row)
            )
            rows.append(f"<tr>{cells}</tr>")
        cls = f' class="{b.css}"' if b.css else ""
        thead = f"<thead><tr>{head}</tr></thead>" if b.header else ""
        return (
            f'<div class="wide"><table{_id(b.anchor)}{cls}>{thead}'
            f"<tbody>{''.join(rows)}</tbody></table></div>"
        )
    if isinstance(b, Figure):
        alt = html.escape(b.caption, quote=True)
        if b.thumb is not None and b.href and not alone:
            data = base64.b64encode(b.thumb).decode("ascii")
            return (
                f'<figure><a href="{html.escape(b.href, quote=True)}">'
                f'<img class="thumb" src="data:{_mime(b.thumb)};base64,{data}" alt="{alt}"'
                f'{_size(b.thumb)} loading="lazy" decoding="async"></a>'
                f"<figcaption>{html.escape(b.caption)} (click for full size)</figcaption></figure>"
            )
        image = b.thumb if b.thumb is not None else b.png
        data = base64.b64encode(image).decode("ascii")
        return (
            f'<figure><img src="data:{_mime(image)};base64,{data}" alt="{alt}"{_size(image)} '
            f'loading="lazy" decoding="async">'
            f"<figcaption>{html.escape(b.caption)}</figcaption></figure>"
        )
    if isinstance(b, Code):
        pre = f"<pre>{html.escape(b.text)}</pre>"
        if b.summary:
            return f"<details><summary>{html.escape(b.summary)}</summary>{pre}</details>"
        return pre
    inner = "\n".join(_block_html(x, alone) for x in b.blocks)
    if isinstance(b, Details):
        return f"<details><summary>{html.escape(b.summary)}</summary>\n{inner}\n</details>"
    if isinstance(b, Columns):
        cols = "".join(
            "<div>" + "\n".join(_block_html(x, alone) for x in g) + "</div>" for g in b.groups
        )
        return f'<div class="cols">{cols}</div>'
    return f"<section{_id(b.anchor)}>\n{inner}\n</section>"


def to_html(title: str, blocks: Sequence[Block], self_contained: bool = False) -> str:
    """One HTML page (UTF-8, inline CSS, embedded images, no script); ``self_contained``: one
    that refers to no other file (a link to one is written as its text, a linked thumbnail
    as the image alone)."""
    body = "\n".join(_block_html(b, self_contained) for b in blocks)
    return printable(
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{html.escape(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        f"{body}\n</body>\n</html>\n"
    )


# ------------------------------------------------------------------------------------------
# Markdown


def _md_escape(text: str) -> str:
    out = text.replace("\\", "\\\\")
    for ch in "*_`[]<>|":
        out = out.replace(ch, "\\" + ch)
    return out.replace("\n", " ")


def _inline_md(c: Content) -> str:
    if isinstance(c, str):
        return _md_escape(c)
    if isinstance(c, Link):
        return f"[{_md_escape(c.text)}](<{c.href}>)"
    if isinstance(c, Badge):
        return f"**{_md_escape(c.text)}**"
    if isinstance(c, Mono):
        return "`" + c.text.replace("`", "'").replace("|", "\\|") + "`"
    return "".join(_inline_md(x) for x in c)


def _block_md(b: Block, figdir: str) -> str:
    if isinstance(b, Heading):
        anchor = f'<a id="{b.anchor}"></a>\n' if b.anchor else ""
        return f"{anchor}{'#' * b.level} {b.text}"
    if isinstance(b, Para):
        text = _inline_md(b.content)
        return f"> {text}" if b.kind == "note" else text
    if isinstance(b, Table):
        anchor = f'<a id="{b.anchor}"></a>\n\n' if b.anchor else ""
        width = len(b.header) or max((len(r) for r in b.rows), default=1)
        head = "| " + " | ".join(_md_escape(h) for h in (b.header or [""] * width)) + " |"
        rule = "|" + "|".join("---:" if i in b.numeric else "---" for i in range(width))
        rows = ["| " + " | ".join(_inline_md(c) for c in row) + " |" for row in b.rows]
        return anchor + "\n".join([head, rule + "|", *rows])
    if isinstance(b, Figure):
        return f"![{_md_escape(b.caption)}](<{figdir}/{b.name}>)\n\n*{_md_escape(b.caption)}*"
    if isinstance(b, Code):
        fence = "~~~" if "```" in b.text else "```"
        block = f"{fence}yaml\n{b.text.rstrip()}\n{fence}"
        if b.summary:
            return f"<details><summary>{b.summary}</summary>\n\n{block}\n\n</details>"
        return block
    if isinstance(b, Details):
        inner = "\n\n".join(_block_md(x, figdir) for x in b.blocks)
        return f"<details><summary>{html.escape(b.summary)}</summary>\n\n{inner}\n\n</details>"
    anchor = f'<a id="{b.anchor}"></a>\n\n' if isinstance(b, Section) else ""
    return anchor + "\n\n".join(_block_md(x, figdir) for x in b.blocks)


def to_markdown(blocks: Sequence[Block], figdir: str) -> str:
    """GitHub-flavoured Markdown; figures referenced as ``<figdir>/<name>`` beside the file."""
    return printable("\n\n".join(_block_md(b, figdir) for b in blocks) + "\n")
