"""`formctl run --laws`: one variant per law on one seed, a column and a figure panel each."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
from matplotlib.image import imread
from typer.testing import CliRunner

from formctl.cli import app

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["--set", "time.duration=8", "--set", "time.settle=4"]


def test_run_laws_writes_a_variant_a_column_and_a_panel_per_law(tmp_path):
    args = [
        "run",
        str(ROOT / "formctl" / "scenarios" / "column3.yaml"),
        "--out",
        str(tmp_path),
        *SHORT,
    ]
    result = CliRunner().invoke(app, [*args, "--laws", "adaptive,integral,none"])
    assert result.exit_code == 0, result.output
    header = next(line for line in result.stdout.splitlines() if "metric" in line)
    assert header.index("adaptive") < header.index("integral") < header.index("baseline")
    (folder,) = (tmp_path / "column3").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert list(summary["variants"]) == ["adaptive", "integral", "baseline"]
    # column3's harmonic m: both compensating laws meet the paper's 5 %, the baseline does not.
    v = summary["variants"]
    assert v["adaptive"]["pass"] and v["integral"]["pass"] and not v["baseline"]["pass"]
    ts = pd.read_csv(folder / "timeseries.csv")
    assert list(pd.unique(ts["variant"])) == ["adaptive", "integral", "baseline"]
    # The report's run section compares every law with the baseline, as adaptive alone.
    report = tmp_path / "report"
    got = CliRunner().invoke(app, ["report", str(folder), "--format", "md", "--out", str(report)])
    assert got.exit_code == 0, got.output
    page = (report / "report.md").read_text()
    head = "| metric | adaptive | integral | baseline | criterion | baseline / adaptive | "
    assert head + "baseline / integral |" in page
    row = next(line for line in page.splitlines() if line.startswith("| path deviation, max"))
    b, i = v["baseline"]["path_deviation_max_m"], v["integral"]["path_deviation_max_m"]
    assert f"{b / i:.3g}×" in row
    assert "| k\\_i (integral action) | 30 s⁻² |" in page  # the default gain, beside μ
    # Fig. 2 stacks one panel per variant: three panels are taller than the default run's two.
    tall = imread(folder / "fig2_trajectories.png").shape[0]
    CliRunner().invoke(app, [*args, "--out", str(tmp_path / "two")])
    (two,) = (tmp_path / "two" / "column3").iterdir()
    assert tall > 1.3 * imread(two / "fig2_trajectories.png").shape[0]


def test_an_unknown_law_is_one_line_and_exit_2(tmp_path):
    args = ["run", str(ROOT / "formctl" / "scenarios" / "column3.yaml"), "--out", str(tmp_path)]
    result = CliRunner().invoke(app, [*args, "--laws", "adaptive,pid"])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "--laws" in lines[0]
    assert not any(tmp_path.iterdir())
