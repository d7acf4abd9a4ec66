"""A command that needs an optional stack refuses before any work when it is missing: one
line naming the extra to install, exit 2, no folder or file written, no kernel compiled."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.cli.common import COMPILE_NOTICE

runner = CliRunner()
SHORT = ["--set", "time.duration=1", "--set", "time.settle=0.5", "--no-plots"]


def cli(*args: object):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    res = cli("run", "column3", "-q", "--out", tmp_path_factory.mktemp("r"), *SHORT)
    assert res.exit_code == 0, res.output
    return Path(res.stdout.strip())


def refused(res, module: str, extra: str) -> None:
    assert res.exit_code == 2, res.output
    (line,) = res.stderr.splitlines()
    assert line.startswith("error: ") and " needs " in line
    assert line.endswith(f"pip install 'formctl[{extra}]'")
    assert COMPILE_NOTICE not in res.output


def nothing_in(folder: Path) -> bool:
    return not folder.exists() or not any(folder.iterdir())


@pytest.mark.parametrize(
    ("hidden", "args", "extra"),
    [
        ("mujoco", ["run", "column3", "--backend", "physics"], "physics"),
        ("foxglove", ["run", "column3", "--live"], "interop"),
        ("mujoco", ["sweep", "mu=0.01,0.05", "--backend", "physics"], "physics"),
        ("distributed", ["sweep", "mu=0.01,0.05", "--scheduler", "tcp://127.0.0.1:1"], "dask"),
    ],
)
def test_simulating_commands_refuse_before_simulating(monkeypatch, tmp_path, hidden, args, extra):
    monkeypatch.setitem(sys.modules, hidden, None)
    res = cli(*args, *SHORT, "--out", tmp_path / "results")
    refused(res, hidden, extra)
    assert nothing_in(tmp_path / "results")


@pytest.mark.parametrize(
    ("hidden", "args", "extra"),
    [
        ("mcap", ["export", "--format", "mcap"], "interop"),
        ("rosbags", ["export", "--format", "rosbag2"], "interop"),
        ("pyarrow", ["export", "--format", "parquet"], "interop"),
        ("imageio_ffmpeg", ["animate"], "video"),
        ("PIL", ["animate", "--gif"], "video"),
    ],
)
def test_exports_refuse_before_writing(monkeypatch, run_dir, tmp_path, hidden, args, extra):
    before = sorted(p.name for p in run_dir.iterdir())
    monkeypatch.setitem(sys.modules, hidden, None)
    res = cli(*args[:1], run_dir, *args[1:], "--out", tmp_path / "out")
    refused(res, hidden, extra)
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in run_dir.iterdir()) == before


def test_evaluate_refuses_an_mcap_without_the_interop_extra(monkeypatch, tmp_path):
    recording = tmp_path / "poses.mcap"
    recording.write_bytes(b"\x89MCAP0\r\n")
    monkeypatch.setitem(sys.modules, "mcap", None)
    res = cli("evaluate", recording, "--scenario", "column3", "--out", tmp_path / "results")
    refused(res, "mcap", "interop")
    assert not (tmp_path / "results").exists()


def test_track_refuses_without_opencv(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "cv2", None)
    res = cli("track", "markers", "--ids", "0-1", "--out", tmp_path / "m.pdf")
    assert res.exit_code == 2
    (line,) = res.stderr.splitlines()
    assert line.endswith("pip install 'formctl[camera]'")
    assert not (tmp_path / "m.pdf").exists()
