"""`formctl report`'s HTML page and Markdown of the fixture folders (`folders`): self-contained,
the index and the sections, figures regenerated or explained, rebuilt in place."""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path
from urllib.parse import unquote, urlparse

from .folders import PNG, Tree, cli, images


def test_html_is_self_contained(html_report: tuple[Path, str]) -> None:
    _, page = html_report
    assert "<script" not in page.lower()
    assert not re.search(r'(src|href)="(https?:)?//', page)
    srcs = images(page)
    assert srcs and all(s.startswith(("data:image/png;base64,", "data:image/webp;")) for s in srcs)
    for s in srcs:  # figures as PNG, thumbnails as WebP: what their data says they are
        data = base64.b64decode(s.split(",", 1)[1])
        if s.startswith("data:image/png"):
            assert data[:8] == PNG
        else:
            assert data[:4] == b"RIFF" and data[8:12] == b"WEBP"


def test_html_index_and_sections(tree: Tree, html_report: tuple[Path, str]) -> None:
    out, page = html_report
    table = page.split('id="verdicts"', 1)[1].split("</table>", 1)[0]
    assert table.count("<tr>") == 1 + 6  # header + the six readable runs
    for run in (tree.plotted, tree.diverged, tree.interrupted, tree.crashed):
        assert f"{run.parent.name}/{run.name}" in table
    assert "DIVERGED at" in table and "INTERRUPTED" in table and "INCOMPLETE" in table
    bad = page.split('id="unreadable"', 1)[1]
    assert str(tree.broken) in bad and str(tree.junk) in bad and "not valid JSON" in bad
    sweeps = page.split('id="sweeps"', 1)[1].split("</table>", 1)[0]
    assert "0.01 ≤ controller.mu ≤ 0.5" in sweeps
    assert sweeps.count("<tr>") == 1 + 4
    # per-run section of the plotted run: comparison table, three figures, scenario, data links
    anchor = "run-column3-" + tree.plotted.name.replace("-", "-")
    section = page.split(f'<section id="{anchor}">', 1)[1].split("</section>", 1)[0]
    assert "Adaptive vs baseline" in section and "baseline / adaptive" in section
    assert len(images(section)) == 3
    assert "Resolved scenario (scenario.yaml)" in section and "mu: 0.05" in section
    hrefs = re.findall(r'<a href="([^"#][^"]*)"', section)
    assert hrefs
    for href in hrefs:  # embedded (data:) or an absolute file:// URL that exists
        if href.startswith("file://"):
            assert Path(unquote(urlparse(href).path)).exists(), href
        else:
            assert href.startswith("data:"), href


def test_missing_figures_are_regenerated_or_explained(
    tree: Tree, html_report: tuple[Path, str]
) -> None:
    out, page = html_report

    def section(path: Path, kind: str = "run") -> str:
        anchor = f"{kind}-{path.parent.name}-{path.name}".replace("_", "-").lower()
        return page.split(f'<section id="{anchor}">', 1)[1].split("</section>", 1)[0]

    assert len(images(section(tree.mu01))) == 3  # --no-plots run: drawn from timeseries.csv
    assert "drawn from timeseries.csv by the report" in section(tree.mu01)
    # as thumbnails, each linked to the full-size PNG the report wrote beside its page
    linked = re.findall(r'<a href="(figures/[^"]+)"><img class="thumb"', section(tree.mu01))
    assert len(linked) == 3
    for href in linked:
        assert (out / unquote(href)).read_bytes()[:8] == PNG
    assert "the run did not finish" in section(tree.crashed)
    full = section(tree.sweep_full, "sweep")
    assert len(images(full)) == 1 and "drawn by the report" not in full
    bare = section(tree.sweep_bare, "sweep")
    assert len(images(bare)) == 1 and "drawn by the report from points.csv" in bare
    assert "(from points.csv)" in bare
    assert len(images(section(tree.sweep_2d, "sweep"))) == 1  # heat map
    assert "Incomplete: not finished" in section(tree.sweep_running, "sweep")


def test_markdown_only_with_pngs_beside(tree: Tree, tmp_path: Path) -> None:
    cli("report", str(tree.plotted), str(tree.sweep_bare), "--format", "md", "--out", str(tmp_path))
    assert not (tmp_path / "index.html").exists()
    md = (tmp_path / "report.md").read_text()
    refs = re.findall(r"!\[[^\]]*\]\(<([^>]+)>\)", md)
    assert len(refs) == 4  # three run figures and the regenerated sweep plot
    for ref in refs:
        assert (tmp_path / ref).read_bytes()[:8] == PNG
    assert "base64" not in md
    assert '<a id="verdicts"></a>' in md and "| **PASS** / **FAIL** |" in md


def test_rebuild_prunes_stale_figures_and_leaves_no_temp_files(tree: Tree, tmp_path: Path) -> None:
    def shown(folder: Path) -> list[str]:  # the figures, not what the report keeps beside
        return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))

    cli("report", str(tree.plotted), str(tree.sweep_full), "--out", str(tmp_path))
    assert len(shown(tmp_path / "figures")) == 4
    # the run's three thumbnails (the sweep's plot is narrower than one: shown as it is)
    assert len(shown(tmp_path / "figures" / ".thumbnails")) == 3
    cli("report", str(tree.sweep_full), "--out", str(tmp_path))
    assert shown(tmp_path / "figures") == ["sweep-column3-mu-20261212-101500-sweep.png"]
    assert shown(tmp_path / "figures" / ".thumbnails") == []
    assert not list(tmp_path.rglob("*.tmp"))


def test_report_folder_inside_results_is_not_listed(tree: Tree, tmp_path: Path) -> None:
    root = tmp_path / "results"
    shutil.copytree(tree.sweep_full, root / "sweeps" / "column3-mu" / tree.sweep_full.name)
    cli("report", "--results", str(root))
    assert (root / "report" / "index.html").exists()
    doc = json.loads(cli("report", "--results", str(root), "--json").stdout)
    assert [e["kind"] for e in doc["entries"]] == ["sweep"]


def test_a_judged_recording_shows_its_metrics(tmp_path: Path) -> None:
    """`formctl evaluate` judges one variant, ``recording``: the verdicts table shows its
    formation error and path deviation where a run shows the adaptive variant's, and its
    section's table has the recording's column."""
    from formctl.report.sections.text import fmt

    from .folders import SCENARIO, SHORT, fresh_run

    root = tmp_path / "results"
    run = fresh_run(root, "--no-plots")
    before = set(root.glob("*/*"))
    cli("evaluate", str(run / "timeseries.csv"), "--scenario", str(SCENARIO), *SHORT,
        "--variant", "adaptive", "--out", str(root), "--no-plots")  # fmt: skip
    (judged,) = set(root.glob("*/*")) - before
    got = json.loads((judged / "summary.json").read_text())["variants"]["recording"]
    out = ["--out", str(tmp_path / "report"), "--no-regenerate"]
    cli("report", str(judged), "--format", "md", *out)
    md = (tmp_path / "report" / "report.md").read_text()
    (row,) = [line for line in md.splitlines() if line.startswith("| [column3/")]
    # formation error max / baseline's, path deviation max / baseline's: no baseline judged
    fe, dev = (
        f"{fmt(got['formation_error_max_pct'])} / —",
        f"{fmt(got['path_deviation_max_m'])} / —",
    )
    assert f"| {fe} | {dev} |" in row
    assert "| metric | recording | criterion |" in md


def test_a_run_over_seeds_shows_its_spread(tmp_path: Path) -> None:
    """`formctl run --seeds 3`: the run's section adds the passes over the seeds and the worst
    case of each criterion with the seed that gave it, the numbers of its summary.json."""
    from formctl.report.sections.text import fmt

    from .folders import fresh_run

    root = tmp_path / "results"
    run = fresh_run(root, "--no-plots", "--seeds", "3")
    spread = json.loads((run / "summary.json").read_text())["seeds"]["variants"]
    cli("report", str(run), "--format", "md", "--out", str(tmp_path / "report"), "--no-regenerate")
    md = (tmp_path / "report" / "report.md").read_text()
    a, b = spread["adaptive"], spread["baseline"]
    (passed,) = [line for line in md.splitlines() if line.startswith("| passed, seeds 1–3 |")]
    assert f"| {a['passed']} / 3 | {b['passed']} / 3 |" in passed
    worst = a["worst"]["formation_error_max_pct"]
    (row,) = [line for line in md.splitlines() if line.startswith("| worst formation error")]
    assert f"{fmt(worst['value'])} % (seed {worst['seed']})" in row
