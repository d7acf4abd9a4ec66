"""`formctl run -q`: for scripts, at most one line on success — the results folder's path on
stdout, nothing on stderr (no table, notes, progress or compile notice); errors still one line."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from formctl.cli import app

SHORT = ["--set", "time.duration=1", "--set", "time.settle=0.5", "--no-plots"]
runner = CliRunner()


def test_quiet_prints_the_results_path_alone(tmp_path):
    res = runner.invoke(app, ["run", "column3", "-q", "--out", str(tmp_path), *SHORT])
    assert res.exit_code == 0, res.output
    (folder,) = (tmp_path / "column3").iterdir()
    assert res.stdout == f"{folder}\n"
    assert res.stderr == ""
    assert (folder / "summary.json").is_file() and not (folder / "INCOMPLETE").exists()


def test_quiet_still_says_what_went_wrong(tmp_path):
    res = runner.invoke(
        app, ["run", "column3", "-q", "--out", str(tmp_path), "--set", "controller.mux=1"]
    )
    assert res.exit_code == 2 and res.stdout == ""
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith("error: ") and "controller.mux" in line
    both = runner.invoke(app, ["run", "column3", "-q", "--json", "--out", str(tmp_path)])
    assert both.exit_code == 2
    assert both.stderr.strip() == (
        "error: --quiet and --json exclude each other: --json prints the summary"
    )
    assert not Path(tmp_path, "column3").exists()
