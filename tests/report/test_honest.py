"""The report says what the folders hold, no more: a sweep's badge counts its passing points
(never PASS for a partial), a run of one variant is captioned as one, thumbnails are wide
enough to read, counts take their plural, and a self-contained report of 16 runs is one file
that needs no other: moved alone to an empty folder, no ``src`` or ``href`` of it names a
file (every image a ``data:`` URI, every link a place in the page or embedded data), and
Chromium shows every image of it."""

from __future__ import annotations

import html.parser
import re
import shutil
from pathlib import Path

import pytest

from formctl.report.read.runs import read_run
from formctl.report.sections.run import caption, run_section
from formctl.report.sections.thumbs import EMBED_BYTES, THUMB_WIDTH

from .folders import Tree, cli, fresh_run

RUNS = 16


class _Refs(html.parser.HTMLParser):
    """Every (tag, attribute, value) of an HTML page that can name another resource."""

    ATTRS = {"src", "href", "srcset", "poster", "data", "action", "background"}

    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []
        self.imgs: list[dict[str, str | None]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for k, v in attrs:
            if k in self.ATTRS:
                self.refs.append((tag, k, v or ""))
        if tag == "img":
            self.imgs.append(dict(attrs))


def _parse(page: str) -> _Refs:
    p = _Refs()
    p.feed(page)
    return p


def test_a_partial_sweep_shows_its_pass_fraction_never_pass(
    tree: Tree, html_report: tuple[Path, str]
) -> None:
    _, page = html_report
    badges = re.findall(r'<span class="badge b-(\w+)">([^<]*)</span>', page)
    counted = [(kind, text) for kind, text in badges if "points pass" in text]
    # sweep_full: 2 of its 6 points pass in every seed (the others diverge or miss a criterion)
    assert ("partial", "PARTIAL · 2/6 points pass") in counted
    assert not any(kind == "pass" and "2/6" in text for kind, text in counted)
    assert all(text.startswith(("PASS", "PARTIAL", "FAIL")) for _, text in counted)
    for kind, text in counted:
        done, total = map(int, re.search(r"(\d+)/(\d+) points", text).groups())
        assert (kind == "pass") == (done == total > 0)


def test_a_run_of_one_variant_is_captioned_as_one(
    tree: Tree, html_report: tuple[Path, str]
) -> None:
    """The tree's interrupted run holds the adaptive variant alone; its section is built for
    the tree's report, whose figures that report drew from the run's timeseries.csv."""
    one = read_run(tree.interrupted)
    assert list(one.variants) == ["adaptive"]
    fig2 = caption("fig2_trajectories.png", one)
    assert "(a)" not in fig2 and "(b)" not in fig2 and "without" not in fig2
    assert fig2.endswith("with Θ (adaptive)")
    out, _ = html_report
    section = run_section(one, out, linked=True)
    shown = [b.caption for b in _figures(section.blocks)]
    assert shown and not any("without (a) and with (b)" in c for c in shown)


def test_a_run_with_its_baseline_keeps_the_papers_caption(tree: Tree) -> None:
    both = read_run(tree.plotted)
    assert caption("fig2_trajectories.png", both).endswith("without (a) and with (b) the tuned Θ")


def _figures(blocks):
    from formctl.report.doc import Columns, Details, Figure, Section

    for b in blocks:
        if isinstance(b, Figure):
            yield b
        elif isinstance(b, Section | Columns | Details):
            yield from _figures(b.blocks)


def test_thumbnails_are_wide_enough_to_read(html_report: tuple[Path, str]) -> None:
    _, page = html_report
    thumbs = [i for i in _parse(page).imgs if i.get("class") == "thumb"]
    assert thumbs
    run_thumbs = [i for i in thumbs if "Fig." in (i.get("alt") or "")]
    assert run_thumbs and all(int(i["width"] or 0) == THUMB_WIDTH >= 480 for i in run_thumbs)


def test_counts_take_their_plural(tmp_path: Path) -> None:
    fresh_run(tmp_path, "--no-plots")
    report = ["--out", str(tmp_path / "report"), "--format", "html", "--no-regenerate"]
    out = cli("report", str(tmp_path), *report)
    assert "1 run, 0 sweeps" in out.stdout
    page = (tmp_path / "report" / "index.html").read_text(encoding="utf-8")
    assert "1 run (" in page and "0 sweeps" in page and "1 runs" not in page


@pytest.fixture(scope="module")
def sixteen(tmp_path_factory: pytest.TempPathFactory, plotted_run: Path) -> Path:
    """16 run folders: one real `formctl run` (figures, a timeseries.csv over the embedding
    limit) copied under its own stamp and new ones; and a self-contained report of them, moved
    alone to an empty folder."""
    root = tmp_path_factory.mktemp("sixteen")
    assert (plotted_run / "timeseries.csv").stat().st_size > EMBED_BYTES
    first = root / plotted_run.parent.name / plotted_run.name
    shutil.copytree(plotted_run, first)
    for k in range(1, RUNS):
        shutil.copytree(first, first.parent / f"20260110-1000{k:02d}")
    out = root.parent / f"{root.name}-report"
    cli("report", str(root), "--self-contained", "--format", "html", "--out", str(out))
    alone = tmp_path_factory.mktemp("alone")
    shutil.move(out / "index.html", alone / "index.html")
    shutil.rmtree(root)  # nothing the page could have linked to is left
    return alone / "index.html"


def test_a_self_contained_report_of_16_runs_refers_to_no_file(sixteen: Path) -> None:
    assert [p.name for p in sixteen.parent.iterdir()] == ["index.html"]
    page = sixteen.read_text(encoding="utf-8")
    refs = _parse(page)
    imgs = [v for tag, k, v in refs.refs if tag == "img" and k == "src"]
    assert len(imgs) == 3 * RUNS  # every run's three figures, each embedded
    assert all(
        src.startswith(("data:image/webp;base64,", "data:image/png;base64,")) for src in imgs
    )
    for tag, k, v in refs.refs:
        assert v.startswith(("#", "data:")), (tag, k, v[:80])
    assert "file://" not in page
    assert len(page) < 5_000_000  # 16 runs in one file that mails: under 5 MB
    # The large data file is named, not linked (nothing to link to in a lone file).
    assert "timeseries.csv (" in page and "in the folder)" in page


def test_a_self_contained_report_opens_alone_in_chromium(sixteen: Path, tmp_path: Path) -> None:
    from .test_browser import CHECK, _browse, _find

    binary = _find()
    if binary is None:
        pytest.skip("no chromium: the parse check above covers the page's references")
    import html as html_lib
    import json

    copy = sixteen.parent / "checked.html"
    copy.write_text(
        sixteen.read_text(encoding="utf-8").replace("</body>", CHECK + "</body>"), "utf-8"
    )
    done = _browse(binary, copy, tmp_path, "--dump-dom")
    copy.unlink()
    assert done.returncode == 0, done.stderr[-2000:]
    found = re.search(r'<pre id="formctl-check">(.*?)</pre>', done.stdout, re.S)
    assert found, done.stdout[:500]
    check = json.loads(html_lib.unescape(found.group(1)))
    assert check["images"] == 3 * RUNS and check["broken"] == []
    assert all(w >= 480 for w in check["widths"])
    assert check["verdictRows"] == RUNS
