"""`formctl report --tag`: the report of the folders labelled with every tag given, and the page
says which filter chose them."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from formctl.cli import app

SHORT = ["--set", "time.duration=2", "--set", "time.settle=1", "--no-plots"]


def _run(root: Path, *labels: str) -> None:
    got = CliRunner().invoke(app, ["run", "column3", "--out", str(root), *SHORT, *labels])
    assert got.exit_code == 0, got.output


def test_report_tag_keeps_the_folders_with_every_tag_given(tmp_path):
    root = tmp_path / "results"
    _run(root, "--name", "a", "--tag", "paper", "--tag", "fig2")
    _run(root, "--name", "b", "--tag", "paper")
    _run(root, "--name", "c")
    sweep = ["sweep", "mu=0.05,0.1", "--out", str(root), "--no-plots", "--tag", "paper"]
    got = CliRunner().invoke(app, [*sweep, "--set", "time.duration=2", "--set", "time.settle=1"])
    assert got.exit_code in (0, 1), got.output

    def kept(*tags: str) -> list[str]:
        args = ["report", str(root), "--json"] + [a for t in tags for a in ("--tag", t)]
        got = CliRunner().invoke(app, args)
        assert got.exit_code == 0, got.output
        return sorted(
            e["kind"] + ":" + Path(e["path"]).name.split("-")[-1]
            for e in json.loads(got.stdout)["entries"]
        )

    everything = kept()
    assert len(everything) == 4
    paper = kept("paper")
    assert len(paper) == 3 and sum(k.startswith("sweep:") for k in paper) == 1
    assert len(kept("paper", "fig2")) == 1
    assert kept("nowhere") == []

    out = tmp_path / "page"
    args = ["report", str(root), "--format", "md", "--no-regenerate", "--out", str(out)]
    args += ["--tag", "fig2"]
    got = CliRunner().invoke(app, args)
    assert got.exit_code == 0, got.output
    page = (out / "report.md").read_text()
    assert "tagged fig2" in page
