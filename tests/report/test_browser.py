"""The report's HTML as a browser renders it: headless Chromium (Debian ``chromium``), offline.

The set-up installs ``chromium`` and ``chromium-driver`` with apt-get when they are missing and
we are root (CI is); the test is skipped, with the reason, only where that is impossible. The
page is opened from a copy into which the test injects a small check (the report itself holds
no script): on ``load`` it records every image's ``naturalWidth`` and the verdict table's rows in
a ``<pre id="formctl-check">``, which ``--dump-dom`` then prints (lazy thumbnails are first
made eager, as scrolling to them would). A screenshot is taken too and must not be blank.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from .folders import images

BROWSERS = ("chromium", "chromium-browser", "google-chrome")

CHECK = """<script>
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var lazy = imgs.filter(function (i) { return i.loading === "lazy"; }).length;
  imgs.forEach(function (i) { i.loading = "eager"; });  // as if scrolled to: load them all
  Promise.all(imgs.map(function (i) {
    return i.complete ? null : new Promise(function (done) {
      i.addEventListener("load", done); i.addEventListener("error", done);
    });
  })).then(function () {
    var table = document.getElementById("verdicts");
    var out = document.createElement("pre");
    out.id = "formctl-check";
    out.textContent = JSON.stringify({
      images: imgs.length,
      lazy: lazy,
      broken: imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
                  .map(function (i) { return i.alt; }),
      widths: imgs.map(function (i) { return i.naturalWidth; }),
      verdictRows: table ? table.querySelectorAll("tbody tr").length : -1,
      badges: Array.prototype.map.call(table ? table.querySelectorAll(".badge") : [],
                                       function (b) { return b.textContent; })
    });
    document.body.appendChild(out);
  });
});
</script>
"""


def _find() -> str | None:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def chromium() -> str:
    """The Chromium binary, installed with apt-get (as root) when missing."""
    found = _find()
    if found:
        return found
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip("chromium is not installed and we are not root to apt-get install it")
    if not shutil.which("apt-get"):
        pytest.skip("chromium is not installed and there is no apt-get to install it")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for cmd in (["apt-get", "update"], ["apt-get", "install", "-y", "chromium", "chromium-driver"]):
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1800)
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
            pytest.skip(f"`{' '.join(cmd)}` failed (exit {done.returncode}): {' | '.join(tail)}")
    found = _find()
    if not found:
        pytest.skip("apt-get installed chromium but no chromium binary is on PATH")
    return found


def _browse(binary: str, page: Path, work: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """Headless Chromium on a file:// page: no network services, a throw-away profile."""
    cmd = [
        binary,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-extensions",
        "--disable-breakpad",
        "--no-first-run",
        "--no-default-browser-check",
        "--hide-scrollbars",
        "--mute-audio",
        f"--user-data-dir={work / 'profile'}",
        "--virtual-time-budget=15000",
        *args,
        page.resolve().as_uri(),
    ]
    env = {**os.environ, "HOME": str(work)}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env, cwd=work)


@pytest.fixture
def report_page(html_report: tuple[Path, str]) -> Path:
    """The HTML report of the fixture tree (`folders.build_tree`): a run with its figures, runs
    written with --no-plots (their figures drawn by the report), a diverged and an interrupted
    run, a sweep with sweep.png, one without (plot drawn from points.csv), a two-parameter one
    (heat map) and an incomplete one."""
    out, _ = html_report
    return out / "index.html"


def test_every_image_loads_and_the_verdict_table_is_there(
    chromium: str, report_page: Path, tmp_path: Path
) -> None:
    page = report_page.read_text(encoding="utf-8")
    assert "<script" not in page.lower()
    copy = tmp_path / "index-checked.html"
    copy.write_text(page.replace("</body>", CHECK + "</body>"), encoding="utf-8")
    done = _browse(chromium, copy, tmp_path, "--dump-dom")
    assert done.returncode == 0, done.stderr[-2000:]
    found = re.search(r'<pre id="formctl-check">(.*?)</pre>', done.stdout, re.S)
    assert found, f"the check did not run; DOM starts {done.stdout[:500]!r}"
    check: dict[str, Any] = json.loads(html.unescape(found.group(1)))
    srcs = images(page)
    embedded = sum(
        src.startswith(("data:image/png;base64,", "data:image/webp;base64,")) for src in srcs
    )
    assert check["images"] == embedded >= 3 + 3 + 2  # run figures ×2, sweep.png, regenerated
    thumbs = page.count('<img class="thumb"')
    assert thumbs >= 3 + 1 and check["lazy"] == check["images"]  # each waits to be scrolled to
    assert check["broken"] == []  # and every image, thumbnail or figure, shows once it is
    assert all(w > 100 for w in check["widths"])
    assert check["verdictRows"] == 6  # the tree's six readable runs
    assert "PASS" in check["badges"] and "FAIL" in check["badges"]
    assert any(b.startswith("DIVERGED at") for b in check["badges"])


def test_screenshot_is_not_blank(chromium: str, report_page: Path, tmp_path: Path) -> None:
    from matplotlib.image import imread

    shot = tmp_path / "page.png"
    done = _browse(
        chromium, report_page, tmp_path, f"--screenshot={shot}", "--window-size=1400,1800"
    )
    assert done.returncode == 0, done.stderr[-2000:]
    pixels = np.asarray(imread(shot))
    assert pixels.shape[:2] == (1800, 1400)
    assert pixels[..., :3].std() > 0.05  # text, tables and badges, not an empty page
