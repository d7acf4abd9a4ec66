"""Progress of long commands off a terminal: one line at most every `LINE_EVERY_S` seconds and
the last one; a terminal gets a rich bar; ``-q`` nothing."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.cli.progress import LINE_EVERY_S, Steps

runner = CliRunner()


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_off_a_terminal_lines_are_spaced_by_the_clock(capsys):
    clock = Clock()
    total, tick = 1000, 0.01  # 10 s of work, a step every 10 ms
    with Steps("export mcap", "ticks", terminal=False, clock=clock) as step:
        for done in range(1, total + 1):
            clock.t += tick
            step(done, total)
    lines = capsys.readouterr().err.splitlines()
    # one line at t = 0.01 s, then one each LINE_EVERY_S, and the last: 4 + 1 for 3 s over 10 s
    assert len(lines) == math.ceil(total * tick / LINE_EVERY_S) + 1
    assert lines[0] == "export mcap: 1/1000 ticks (0 %)"
    assert lines[1] == "export mcap: 301/1000 ticks (30 %)"  # 3 s after the first
    assert lines[-1] == "export mcap: 1000/1000 ticks (100 %)"


def test_the_last_line_is_said_once_and_a_fast_job_says_little(capsys):
    clock = Clock()
    with Steps("animate mp4", "frames", terminal=False, clock=clock) as step:
        for done in range(1, 51):  # 50 frames in no time at all
            step(done, 50)
        step(50, 50)
    assert capsys.readouterr().err.splitlines() == [
        "animate mp4: 1/50 frames (2 %)",
        "animate mp4: 50/50 frames (100 %)",
    ]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    res = runner.invoke(
        app,
        ["run", "column3", "-q", "--no-plots", "--out", str(tmp_path_factory.mktemp("r")),
         "--set", "time.duration=12", "--set", "time.settle=1"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    return Path(res.stdout.strip())


def test_export_reports_its_ticks_off_a_terminal_and_nothing_when_quiet(run_dir, tmp_path):
    pytest.importorskip("mcap")
    t0 = time.monotonic()
    res = runner.invoke(app, ["export", str(run_dir), "--out", str(tmp_path / "a.mcap")])
    took = time.monotonic() - t0
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("export mcap: ")]
    # 2 variants × 1200 ticks, reported each 100
    assert lines[0].startswith("export mcap: 100/2400 ticks")
    assert lines[-1] == "export mcap: 2400/2400 ticks (100 %)"
    assert len(lines) <= 2 + took / LINE_EVERY_S  # not one per 100 ticks: 24 calls
    quiet = runner.invoke(app, ["export", str(run_dir), "-q", "--out", str(tmp_path / "b.mcap")])
    assert quiet.exit_code == 0 and quiet.stderr == ""
    assert quiet.stdout == f"{tmp_path / 'b.mcap'}\n"
