"""formctl.report.sections.drawn: the figures a report draws (a --no-plots run's, a sweep's
plot from points.csv) are drawn once per report folder.

A report rebuilt in the same folder shows the figures it drew before, byte for byte what a
fresh draw gives (the page and the Markdown are the same bytes as a report drawn afresh in a
new folder), as long as what they were drawn from is unchanged; another style, an edited
timeseries.csv, an edited kept figure or an unreadable manifest draw them again.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import NamedTuple

import pytest

from formctl.report.sections import run as run_sections
from formctl.report.sections.drawn import FIGURES, MANIFEST, THUMBNAILS

from .folders import PNG, cli, fresh_run

#: SOURCE_DATE_EPOCH of the reports of `drawn`: 2026-01-02 03:04:05 UTC.
EPOCH = "1767323045"

Draws = list[list[str]]


class Report(NamedTuple):
    out: Path  # the report folder
    draws: Draws  # the figures the report drew


@pytest.fixture(scope="module")
def plain(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results root holding one run written with --no-plots, of the adaptive variant (the
    report draws its three figures)."""
    root = tmp_path_factory.mktemp("results")
    fresh_run(root, "--no-plots", "--no-baseline")
    return root


def _report(results: Path, out: Path, *extra: str) -> None:
    cli("report", str(results), "--out", str(out), "-q", *extra)


def _page(path: Path) -> bytes:
    """A report page's bytes without the minute it was generated in (two reports a few seconds
    apart can straddle a minute)."""
    return re.sub(rb"Generated \d{4}-\d\d-\d\d \d\d:\d\d", b"Generated <when>", path.read_bytes())


def _counting(monkeypatch: pytest.MonkeyPatch) -> Draws:
    """The figures each report draws from here on (the names asked of the regeneration, per
    call)."""
    calls: Draws = []
    draw = run_sections._regenerate_run_figures

    def counted(e, missing):
        calls.append(list(missing))
        return draw(e, missing)

    monkeypatch.setattr(run_sections, "_regenerate_run_figures", counted)
    return calls


@pytest.fixture
def draws(monkeypatch: pytest.MonkeyPatch) -> Draws:
    """The figures each report of the test draws."""
    return _counting(monkeypatch)


@pytest.fixture(scope="module")
def drawn(plain: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Report]:
    """Two reports of `plain`, ``kept`` and ``fresh``, each into a new folder at
    SOURCE_DATE_EPOCH=`EPOCH`: each draws the figures afresh. Tests rebuild copies of them."""
    reports = {}
    for name in ("kept", "fresh"):
        out = tmp_path_factory.mktemp(name) / "report"
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("SOURCE_DATE_EPOCH", EPOCH)
            calls = _counting(mp)
            _report(plain, out)
        reports[name] = Report(out, calls)
    return reports


def _rebuilt(report: Report, out: Path, results: Path, *extra: str) -> Path:
    """``out``: a copy of the folder of ``report``, into which a report of ``results`` is
    built again."""
    shutil.copytree(report.out, out)
    _report(results, out, *extra)
    return out


def test_a_rebuilt_report_shows_the_figures_it_drew_as_a_fresh_draw_gives(
    plain, drawn, tmp_path, draws
):
    first, fresh = drawn["kept"], drawn["fresh"]
    assert [len(d) for d in first.draws] == [len(d) for d in fresh.draws] == [3]
    kept = _rebuilt(first, tmp_path / "kept", plain)
    assert draws == []  # nothing drawn the second time
    for name in ("index.html", "report.md"):
        assert _page(kept / name) == _page(fresh.out / name), name
    pngs = sorted(p.name for p in (kept / FIGURES).glob("*.png"))
    assert len(pngs) == 3
    for name in pngs:
        assert (kept / FIGURES / name).read_bytes() == (fresh.out / FIGURES / name).read_bytes()
    doc = json.loads((kept / FIGURES / MANIFEST).read_text())["drawn"]
    assert sorted(doc) == pngs
    assert all(len(e["key"]) == len(e["sha256"]) == 64 for e in doc.values())


def test_other_inputs_or_an_edited_figure_are_drawn_again(plain, drawn, tmp_path, draws):
    first = drawn["kept"]
    out = tmp_path / "report"
    shutil.copytree(first.out, out)
    (fig,) = [p for p in (out / FIGURES).glob("*.png") if "fig3a" in p.name]
    drawn_png = fig.read_bytes()
    fig.write_bytes(drawn_png[:-10])  # a kept figure edited: that one again, rewritten whole
    _report(plain, out)
    assert [len(d) for d in first.draws + draws] == [3, 1] and "fig3a" in draws[-1][0]
    assert fig.read_bytes() == drawn_png and drawn_png[:8] == PNG
    (out / FIGURES / MANIFEST).write_text("{not json")  # unreadable: all again, no error
    _report(plain, out)
    assert [len(d) for d in first.draws + draws] == [3, 1, 3]
    _report(plain, out, "--style", "paper")  # another style: every figure again
    assert [len(d) for d in first.draws + draws] == [3, 1, 3, 3]


def test_an_edited_timeseries_is_drawn_again(plain, drawn, tmp_path, draws):
    root = tmp_path / "results"
    shutil.copytree(plain, root)
    (run,) = root.glob("*/*")
    first = drawn["kept"]
    out = _rebuilt(first, tmp_path / "report", root)
    assert draws == []  # the same files in another folder: their figures are kept
    ts = run / "timeseries.csv"
    ts.write_text(ts.read_text().replace("\n", "\r\n", 1))  # the same rows, other bytes
    _report(root, out)
    assert [len(d) for d in first.draws + draws] == [3, 3]


def test_a_self_contained_page_keeps_nothing_beside_it(plain, tmp_path, draws):
    out = tmp_path / "one"
    _report(plain, out, "--self-contained", "--format", "html")
    _report(plain, out, "--self-contained", "--format", "html")
    assert [len(d) for d in draws] == [3, 3] and not (out / FIGURES).exists()


def test_a_sweeps_plot_drawn_from_points_csv_is_kept_too(tree, tmp_path, monkeypatch):
    from formctl.figures import compare

    curves: list[str] = []
    draw = compare.sweep_curve

    def counted(*args, **kw):
        curves.append(args[-1])
        return draw(*args, **kw)

    monkeypatch.setattr(compare, "sweep_curve", counted)
    kept, fresh = tmp_path / "kept", tmp_path / "fresh"
    for out in (kept, kept, fresh):
        _report(tree.sweep_bare, out)
    assert len(curves) == 2  # the second report into `kept` drew none
    assert _page(kept / "index.html") == _page(fresh / "index.html")
    (name,) = json.loads((kept / FIGURES / MANIFEST).read_text())["drawn"]
    assert name.endswith("-sweep-regenerated.png")


def test_a_rebuilt_linked_page_embeds_the_thumbnails_it_made(plotted_run, tmp_path, monkeypatch):
    """A run with its figures: the first report makes their three thumbnails, the next one
    none (the page the same bytes), an edited kept thumbnail is made again."""
    from formctl.report.sections import thumbs

    root = tmp_path / "results"
    shutil.copytree(plotted_run, root / plotted_run.parent.name / plotted_run.name)
    made: list[int] = []
    scale = thumbs._scaled.__wrapped__

    def counted(png: bytes, width: int) -> bytes:
        made.append(width)
        return scale(png, width)

    monkeypatch.setattr(thumbs, "_scaled", counted)
    out = tmp_path / "report"
    _report(root, out, "--format", "html")
    first = _page(out / "index.html")
    assert made == [thumbs.THUMB_WIDTH] * 3
    _report(root, out, "--format", "html")
    assert len(made) == 3 and _page(out / "index.html") == first
    kept = sorted((out / FIGURES / THUMBNAILS).iterdir())
    assert len(kept) == 3
    kept[0].write_bytes(kept[0].read_bytes()[:-4])
    _report(root, out, "--format", "html")
    assert len(made) == 4 and _page(out / "index.html") == first


def test_with_source_date_epoch_a_rebuilt_report_is_the_same_bytes(
    plain, drawn, tmp_path, monkeypatch, draws
):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    kept = _rebuilt(drawn["kept"], tmp_path / "kept", plain)
    assert draws == []
    fresh = drawn["fresh"].out
    for name in ("index.html", "report.md"):
        assert (kept / name).read_bytes() == (fresh / name).read_bytes(), name
    assert "Generated 2026-01-02 03:04 by formctl" in (kept / "index.html").read_text("utf-8")
    index = json.loads(cli("report", str(plain), "--json").stdout)
    assert index["generated"] == "2026-01-02T03:04:05+00:00"


@pytest.mark.parametrize("value", ["yesterday", "1.5e9", "99999999999999999999"])
def test_a_source_date_epoch_that_is_no_time_is_one_line_and_writes_nothing(
    plain, tmp_path, monkeypatch, value
):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    out = tmp_path / "report"
    bad = cli("report", str(plain), "--out", str(out), ok=False)
    assert bad.exit_code == 2
    assert bad.output.strip().splitlines() == [
        f"error: SOURCE_DATE_EPOCH={value!r}: not a time in whole seconds since 1970-01-01 UTC"
    ]
    assert not out.exists()
