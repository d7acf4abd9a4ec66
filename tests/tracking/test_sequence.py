"""Image sequences and the clocks of recorded frames: `formctl track --images` takes a folder,
a glob or a numbered pattern; a recording's ``t`` is the start plus its own frame time, so it
advances by exactly 1 / fps per frame however fast the frames decode; ``--duration`` counts
stream time; a run without poses prints no NaN."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.errors import InputError
from formctl.tracking.render import SyntheticCamera
from formctl.tracking.sequence import image_paths
from tests.tracking.conftest import camera, random_poses, scenario_yaml, scene

IDS = [1, 2, 3]


@pytest.fixture
def flat(tmp_path, rng) -> tuple[Path, Path]:
    """Five numbered frames of a flat arena (no calibration needed) and its scenario."""
    cal, pose = camera()
    cam = SyntheticCamera(cal, pose, scene(height=0.0), seed=21)
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(5):
        cv2.imwrite(str(folder / f"frame{k:05d}.png"), cam.render(IDS, random_poses(rng, 3)))
    return folder, scenario_yaml(tmp_path / "flat.yaml", None, height=None)


def _track(scen: Path, log: Path, *args: str):
    res = CliRunner().invoke(app, ["track", "-S", str(scen), "--log", str(log), *args])
    assert res.exit_code == 0, res.output
    return res, pd.read_csv(log)


def test_an_image_sequence_is_tracked_on_its_own_clock(flat, tmp_path):
    folder, scen = flat
    pattern = str(folder / "frame%05d.png")
    for k, (how, pace) in enumerate(
        [(["--images", pattern], "--no-pace"), (["--images", str(folder / "*.png")], "--pace")]
    ):
        res, df = _track(scen, tmp_path / f"t{k}.csv", *how, "--fps", "10", pace)
        assert "5 frames tracked" in res.stdout and "at 10 fps" in res.stderr
        assert len(df) == 15
        t = df.groupby("frame")["t"].first().to_numpy()
        assert np.allclose(np.diff(t), 0.1, atol=2e-6)  # the frames' times, not the reads'
        assert np.allclose(df.groupby("frame")["frame_time"].first(), np.arange(5) / 10)
    res, _ = _track(scen, tmp_path / "v.csv", "--video", pattern, "--fps", "10", "--no-pace")
    assert "5 frames tracked" in res.stdout


def test_duration_counts_stream_time(flat, tmp_path):
    folder, scen = flat
    res, df = _track(
        scen,
        tmp_path / "d.csv",
        "--images",
        str(folder),
        "--fps",
        "10",
        "--duration",
        "0.25",
        "--no-pace",
    )
    assert "3 frames tracked" in res.stdout  # stream times 0, 0.1, 0.2 s
    assert sorted(df["frame"].unique()) == [0, 1, 2]


def test_a_run_without_poses_prints_no_nan(tmp_path):
    cal, pose = camera()
    folder = tmp_path / "empty"
    folder.mkdir()
    blank = SyntheticCamera(cal, pose, scene(height=0.0), seed=22).render([], np.zeros((0, 3)))
    for k in range(2):
        cv2.imwrite(str(folder / f"f{k}.png"), blank)
    scen = scenario_yaml(tmp_path / "flat.yaml", None, height=None)
    res = CliRunner().invoke(
        app, ["track", "-S", str(scen), "--images", str(folder), "--log", str(tmp_path / "l.csv")]
    )
    assert res.exit_code == 0, res.output
    assert "0 poses" in res.stdout and "nan" not in res.stdout.lower()


def test_sequences_in_natural_order_and_refusals(tmp_path):
    for name in ("f10.png", "f2.png", "f1.png", "notes.txt"):
        (tmp_path / name).write_bytes(b"")
    assert [Path(p).name for p in image_paths(str(tmp_path))] == ["f1.png", "f2.png", "f10.png"]
    assert [Path(p).name for p in image_paths(str(tmp_path / "f*.png"))][-1] == "f10.png"
    assert [Path(p).name for p in image_paths(str(tmp_path / "f%d.png"))] == ["f1.png", "f2.png"]
    with pytest.raises(InputError, match="no image files"):
        image_paths(str(tmp_path / "none*.png"))
