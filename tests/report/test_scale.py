"""A report of 200 runs: filters (--since, --last, --scenario), thumbnails linked to the full
figures, small files embedded and large ones linked by absolute file:// URL (the page works
when copied), provenance shown, and the page under 20 MB."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from formctl.report.sections.thumbs import THUMB_WIDTH

from .folders import cli

RUNS = 200


def _copies(root: Path, run: Path, n: int) -> Path:
    """n run folders in root: ``run`` (a real `formctl run`, figures included) copied under its
    own stamp, and n - 1 more under new stamps whose files are hard links to that copy's."""
    first = root / run.parent.name / run.name
    shutil.copytree(run, first)
    for k in range(1, n):
        stamp = f"20260110-10{k // 60:02d}{k % 60:02d}"
        shutil.copytree(first, first.parent / stamp, copy_function=os.link)
    return root


@pytest.fixture(scope="module")
def many(tmp_path_factory, plotted_run) -> Path:
    return _copies(tmp_path_factory.mktemp("many"), plotted_run, RUNS)


@pytest.fixture(scope="module")
def few(tmp_path_factory, plotted_run) -> Path:
    return _copies(tmp_path_factory.mktemp("few"), plotted_run, 12)


def _page(root: Path, *args: str) -> str:
    out = root.parent / f"report-{abs(hash(args))}"
    cli("report", str(root), "--format", "html", "--out", str(out), *args)
    return (out / "index.html").read_text(encoding="utf-8")


def test_two_hundred_runs_stay_under_20_mb_with_thumbnails_and_working_links(many):
    page = _page(many)
    size = len(page.encode())
    assert size < 20_000_000, f"{size / 1e6:.1f} MB"
    thumbs = re.findall(r'<a href="(file://[^"]+)"><img class="thumb" src="data:image/webp', page)
    assert len(thumbs) == 3 * RUNS
    # Opens at once: each thumbnail sized before it is decoded and loaded when scrolled to,
    # each run's section laid out when it nears the screen.
    tags = re.findall(r'<img class="thumb"[^>]*>', page)
    assert all(
        re.search(rf' width="{THUMB_WIDTH}" height="\d+" loading="lazy" decoding="async"', t)
        for t in tags
    )
    assert "section { content-visibility: auto;" in page
    for url in set(thumbs):
        assert Path(unquote(urlparse(url).path)).is_file()
    hrefs = re.findall(r'href="([^"]*)"', page)
    relative = [h for h in hrefs if not h.startswith(("#", "data:", "file://"))]
    assert relative == []  # nothing that breaks when the page is mailed
    assert page.count('download="summary.json"') == RUNS  # small files travel with the page
    assert re.search(r'href="file://[^"]+/timeseries.csv"', page)  # large ones by absolute URL
    assert page.count("Provenance: what produced this result") == RUNS


def test_last_scenario_and_since_choose_the_folders(few):
    def runs(page: str) -> int:
        return len(re.findall(r"<h3>Run ", page))

    last5 = _page(few, "--last", "5")
    assert runs(last5) == 5 and "Selected: the newest 5." in last5
    assert runs(_page(few, "--scenario", "column3", "--last", "3")) == 3
    assert runs(_page(few, "--scenario", "nosuch")) == 0
    assert runs(_page(few, "--since", "1d")) == 12  # all written (copied) just now
    assert runs(_page(few, "--since", "2999-01-01")) == 0
    res = cli("report", str(few), "--since", "yesterday-ish", ok=False)
    assert res.exit_code == 2 and "--since yesterday-ish: expected a date" in res.stderr
