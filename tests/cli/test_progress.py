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
    # one line at each LINE_EVERY_S (3, 6, 9 s) and the last: 4 for 10 s of work
    assert len(lines) == math.floor(total * tick / LINE_EVERY_S) + 1
    assert lines[0] == "export mcap: 300/1000 ticks (30 %)"
    assert lines[-2] == "export mcap: 900/1000 ticks (90 %)"
    assert lines[-1] == "export mcap: 1000/1000 ticks (100 %)"


def test_work_shorter_than_the_spacing_says_nothing(capsys):
    clock = Clock()
    with Steps("animate mp4", "frames", terminal=False, clock=clock) as step:
        for done in range(1, 51):  # 50 frames in 2.5 s
            clock.t += 0.05
            step(done, 50)
        step(50, 50)
    assert capsys.readouterr().err == ""


def test_the_last_line_is_said_once(capsys):
    clock = Clock()
    with Steps("identify: bootstrap", "resamples", terminal=False, clock=clock) as step:
        clock.t += 5.0
        step(1, 2)
        step(2, 2)
        step(2, 2)
    assert capsys.readouterr().err.splitlines() == [
        "identify: bootstrap: 1/2 resamples (50 %)",
        "identify: bootstrap: 2/2 resamples (100 %)",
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
    # 2 variants × 1200 ticks, reported each 100 ticks: 24 calls, a line only each 3 s of them
    assert len(lines) <= took / LINE_EVERY_S + 1
    assert lines == [] or lines[-1] == "export mcap: 2400/2400 ticks (100 %)"
    quiet = runner.invoke(app, ["export", str(run_dir), "-q", "--out", str(tmp_path / "b.mcap")])
    assert quiet.exit_code == 0 and quiet.stderr == ""
    assert quiet.stdout == f"{tmp_path / 'b.mcap'}\n"
