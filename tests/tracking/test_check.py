"""`formctl track check`: on a correct flat set-up it says ready and draws what it found; on a
set-up with an anchor's yaw written wrong, a robot missing and a stray marker it names each
one, says what to change, and exits 2."""

from __future__ import annotations

import cv2
from typer.testing import CliRunner

from formctl.cli import app
from formctl.tracking.render import SyntheticCamera
from tests.tracking.conftest import camera, random_poses, scenario_yaml, scene


def _frames(tmp_path, rng, ids):
    cal, pose = camera()
    cam = SyntheticCamera(cal, pose, scene(height=0.0), seed=51)
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(2):
        cv2.imwrite(str(folder / f"f{k}.png"), cam.render(ids, random_poses(rng, len(ids))))
    return folder


def test_a_correct_set_up_is_ready(tmp_path, rng):
    folder = _frames(tmp_path, rng, [1, 2, 3])
    scen = scenario_yaml(tmp_path / "a.yaml", None, height=None)
    png = tmp_path / "check.png"
    res = CliRunner().invoke(
        app, ["track", "check", "-S", str(scen), "--images", str(folder), "--out", str(png)]
    )
    assert res.exit_code == 0, res.output
    assert "floor frame by floor homography (no calibration)" in res.stdout
    assert "robot id 2: seen in 2/2 frames, marker 22 px" in res.stdout
    assert "same distance from the image centre" in res.stdout  # four corner anchors
    assert res.stdout.strip().endswith("ready: `formctl track` will start on this set-up")
    img = cv2.imread(str(png))
    assert img.shape == (720, 1280, 3)
    green = (img[..., 1] > 150) & (img[..., 0] < 50) & (img[..., 2] < 50)
    assert green.sum() > 4 * 40  # the four anchors outlined


def test_what_is_wrong_is_named_with_what_to_do(tmp_path, rng):
    folder = _frames(tmp_path, rng, [1, 3, 9])  # robot 2 absent, a stray id 9
    scen = scenario_yaml(tmp_path / "b.yaml", None, height=None)
    text = scen.read_text().replace(
        "{id: 47, position: [1.95, 0.05]}", "{id: 47, position: [1.95, 0.05], yaw: 90}"
    )
    scen.write_text(text)
    res = CliRunner().invoke(app, ["track", "check", "-S", str(scen), "--images", str(folder)])
    assert res.exit_code == 2, res.output
    fixes = [ln for ln in res.stdout.splitlines() if ln.startswith("fix: ")]
    assert any("anchor 47 fits" in f and "yaw" in f for f in fixes), fixes
    assert any("robot id 2 is not seen" in f for f in fixes)
    assert any("marker ids [9] are in view" in f for f in fixes)
    assert len(fixes) == 3
    assert "error: the set-up is not ready: 3 things to fix" in res.stderr
