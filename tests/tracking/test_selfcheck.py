"""The floor frame judges itself (`formctl.tracking.selfcheck`), and a flat arena needs no
calibration (the floor homography).

Numbers: on the synthetic frames the detector leaves ~0.1 px per corner, so a correct set-up
fits its anchors at 0.1-0.15 px RMS, an order of magnitude under the default limit of 1 px.
A calibration that leaves out the lens's distortion (k1 = −0.12, a webcam's order) puts robots
~9 mm off in the middle of the arena; anchors at two distances from the image centre (corners
and the middle of the long edges) expose it at ~2 px. An anchor whose stated yaw is off by 90°
has its corners ~35 mm (~15 px) from where they are said to be. An anchor moved 3 cm after the
start pulls the fit ~1-2 px off.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from formctl.backends.epuck.trackers import parse_message
from formctl.cli import app
from formctl.errors import InputError
from formctl.scenario import load_scenario
from formctl.tracking.camera import Calibration
from formctl.tracking.floor import locate_floor, robot_poses
from formctl.tracking.frames import from_images
from formctl.tracking.markers import MarkerDetector
from formctl.tracking.outputs import datagram
from formctl.tracking.render import Scene, SyntheticCamera
from formctl.tracking.tracker import Tracker, TrackerSetup
from tests.tracking.conftest import (
    EDGE_ANCHORS,
    HEIGHT,
    SIZE,
    anchors,
    camera,
    random_poses,
    scenario_yaml,
    scene,
)

IDS = [1, 2, 3]
K1 = np.array([-0.12, 0.03, 0.0, 0.0, 0.0])


def _distorted_camera() -> tuple[Calibration, SyntheticCamera]:
    """A webcam-like lens (barrel distortion), tilted 5°, over the arena with edge anchors."""
    cal, pose = camera(tilt=np.radians(5))
    true = Calibration(cal.camera_matrix.copy(), K1.copy(), cal.image_size)
    return true, SyntheticCamera(true, pose, scene(EDGE_ANCHORS), seed=11)


def _video(path, images) -> None:
    h, w = images[0].shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"FFV1"), 30, (w, h), False)
    for img in images:
        writer.write(img)
    writer.release()


def test_a_calibration_without_the_lens_distortion_is_refused_naming_the_error(tmp_path, rng):
    true, cam = _distorted_camera()
    truths = [random_poses(rng, 3) for _ in range(2)]
    images = [cam.render(IDS, t) for t in truths]
    # What the refusal prevents: the wrong intrinsics put robots millimetres off.
    nominal = Calibration(true.camera_matrix.copy(), np.zeros(5), true.image_size)
    det = MarkerDetector().detect(images[0])
    fix = locate_floor(det, anchors(EDGE_ANCHORS), nominal)
    assert fix is not None
    r = robot_poses(det.select(set(IDS)), fix, nominal, SIZE, HEIGHT)
    worst = max(
        np.hypot(*(p[:2] - truths[0][i - 1, :2])) for i, p in zip(r.ids, r.poses, strict=True)
    )
    assert worst > 0.005
    video = tmp_path / "arena.avi"
    _video(video, images)
    for name, cal in (("wrong.json", nominal), ("right.json", true)):
        (tmp_path / name).write_text(json.dumps(cal.to_json()))
    scen = scenario_yaml(tmp_path / "arena.yaml", tmp_path / "wrong.json", which=EDGE_ANCHORS)
    args = ["track", "-S", str(scen), "--video", str(video), "--no-pace"]
    res = CliRunner().invoke(app, [*args, "--log", str(tmp_path / "wrong.csv")])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and res.stderr.strip().endswith(lines[0]), res.stderr
    rms = float(lines[0].split("reprojection RMS of ")[1].split(" px")[0])
    assert rms > 1.0 and "above tracking.max_anchor_px 1" in lines[0]
    assert all(f"{i}: " in lines[0] for i, _ in EDGE_ANCHORS)  # each anchor's own error
    assert not (tmp_path / "wrong.csv").exists()
    res = CliRunner().invoke(
        app,
        [*args, "--calibration", str(tmp_path / "right.json"), "--log", str(tmp_path / "ok.csv")],
    )
    assert res.exit_code == 0, res.output
    note = res.stderr.split("reprojection RMS ")[1]
    assert float(note.split(" px")[0]) < 0.3 and "from 6 anchors" in res.stderr
    assert "same distance from the image centre" not in res.stderr  # corners and edges


def test_an_anchor_with_a_wrong_yaw_is_refused_and_named_first(rng):
    cal, pose = camera()
    cam = SyntheticCamera(cal, pose, scene(), seed=12)
    stated = anchors()
    stated.up[1] += np.pi / 2  # anchor 47 written down with yaw 90 where it lies at 0
    tracker = Tracker(TrackerSetup(cal, stated, IDS, SIZE, HEIGHT, "DICT_4X4_50"))
    with pytest.raises(InputError, match=r"reprojection RMS of \d+\.\d\d px") as exc:
        tracker.process(next(from_images([cam.render(IDS, random_poses(rng, 3))])))
    named = str(exc.value).split("(anchor ")[1]
    assert named.startswith("47: ")


def test_mid_run_a_moved_anchor_marks_the_poses_degraded_and_says_so_once(rng):
    cal, pose = camera()
    moved = anchors()
    moved.centre[1] += [0.03, 0.0]  # anchor 47 pushed 3 cm along +x after the start
    good = SyntheticCamera(cal, pose, scene(), seed=13)
    bumped = SyntheticCamera(cal, pose, Scene(moved, marker_size=SIZE, marker_height=HEIGHT))
    truth = random_poses(rng, 3)
    cams = [good, good, bumped, bumped, bumped, good]
    frames = from_images([c.render(IDS, truth) for c in cams])
    tracker = Tracker(TrackerSetup(cal, anchors(), IDS, SIZE, HEIGHT, "DICT_4X4_50"))
    out = [tracker.process(f) for f in frames]
    assert [tf.degraded for tf in out] == [False, False, True, True, True, False]
    assert [len(tf.notes) for tf in out] == [2, 0, 1, 0, 0, 1]
    assert "same distance from the image centre" in out[0].notes[1]  # four corner anchors
    assert "poses are marked degraded" in out[2].notes[0] and "47: " in out[2].notes[0]
    assert "fits again" in out[5].notes[0]
    for tf in out:
        data = datagram(tf)
        assert data is not None
        msg = json.loads(data)
        assert len(parse_message(data)) == 3  # drive's reader takes it as before
        assert msg.get("degraded", False) == tf.degraded
        sd = np.array([r["sd"] for r in msg["robots"]])
        err = np.array(
            [
                np.hypot(*(p[:2] - truth[i - 1, :2]))
                for i, p in zip(tf.robots.ids, tf.robots.poses, strict=True)
            ]
        )
        if tf.degraded:  # the uncertainty grows with the fit's error
            assert sd.min() > 0.001
        else:  # correct set-up: a fraction of a millimetre, not below the error made
            assert 0 < sd.max() < 0.001 and np.sqrt(np.mean(err**2)) < 2 * sd.mean()


def test_a_flat_arena_needs_no_calibration(rng):
    """Markers flat on the floor, camera tilted 5°, no calibration: the floor homography
    from the four anchors meets the targets p99 ≤ 1.5 mm, ≤ 2°, ≥ 99 % detected. The same
    frames with the markers 5 cm up do not (~16 mm of parallax 0.8 m off-axis), so the
    figures can fail."""
    cal, pose = camera(tilt=np.radians(5))
    ids = list(range(6))
    det = MarkerDetector()
    for height, ok in ((0.0, True), (HEIGHT, False)):
        cam = SyntheticCamera(cal, pose, scene(height=height), seed=14)
        pos, head, seen, frames = [], [], 0, 24 if ok else 4
        for _ in range(frames):
            truth = random_poses(rng, 6)
            d = det.detect(cam.render(ids, truth))
            fix = locate_floor(d, anchors(), None)
            assert fix is not None and fix.homography is not None and fix.rms_px < 0.3
            r = robot_poses(d.select(set(ids)), fix, None, SIZE, 0.0)
            for i, p in zip(r.ids.tolist(), r.poses, strict=True):
                seen += 1
                pos.append(np.hypot(*(p[:2] - truth[i, :2])))
                head.append(abs((p[2] - truth[i, 2] + np.pi) % (2 * np.pi) - np.pi))
        p99 = np.percentile(pos, 99)
        if ok:
            assert seen / (frames * 6) >= 0.99
            assert p99 <= 0.0015 and np.degrees(np.percentile(head, 99)) <= 2.0
        else:
            assert p99 > 0.0015


def test_a_flat_arena_tracked_from_the_command_line_without_calibration(tmp_path, rng):
    cal, pose = camera()
    cam = SyntheticCamera(cal, pose, scene(height=0.0), seed=15)
    truth = [random_poses(rng, 3) for _ in range(3)]
    video = tmp_path / "flat.avi"
    _video(video, [cam.render(IDS, t) for t in truth])
    scen = scenario_yaml(tmp_path / "flat.yaml", None, height=None)
    log = tmp_path / "track.csv"
    res = CliRunner().invoke(
        app, ["track", "-S", str(scen), "--video", str(video), "--no-pace", "--log", str(log)]
    )
    assert res.exit_code == 0, res.output
    assert "floor frame (floor homography, no calibration) from 4 anchors" in res.stderr
    import pandas as pd

    df = pd.read_csv(log)
    assert len(df) == 9 and (df["anchor_px"] < 0.3).all() and (df["flag"].isna()).all()
    for _, row in df.iterrows():
        t = truth[int(row["frame"])][int(row["id"]) - 1]
        assert np.hypot(row["x"] - t[0], row["y"] - t[1]) < 0.0015


def test_the_marker_height_is_never_assumed(tmp_path):
    """With a calibration the height must be given; without one it can only be 0."""
    cal, _ = camera()
    calib = tmp_path / "cal.json"
    calib.write_text(json.dumps(cal.to_json()))
    s = load_scenario(scenario_yaml(tmp_path / "a.yaml", calib, height=None))
    with pytest.raises(InputError, match="tracking.marker_height: required with a calibration"):
        TrackerSetup.from_scenario(s)
    s = load_scenario(scenario_yaml(tmp_path / "b.yaml", None, height=0.05))
    with pytest.raises(InputError, match="markers above the floor need a calibration"):
        TrackerSetup.from_scenario(s)
    setup = TrackerSetup.from_scenario(
        load_scenario(scenario_yaml(tmp_path / "c.yaml", None, height=None))
    )
    assert setup.calibration is None and setup.marker_height == 0.0
    setup = TrackerSetup.from_scenario(load_scenario(scenario_yaml(tmp_path / "d.yaml", calib)))
    assert setup.calibration is not None and setup.marker_height == HEIGHT


def test_the_yaw_figure_shows_the_convention_the_tracker_reads():
    """docs/img/anchor-yaw.png: the marker detector, run on the figure itself, finds each
    anchor's top edge facing 90° + yaw (counter-clockwise from +x) in the figure's axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from formctl.figures.anchor_yaw import YAWS, yaw_figure

    canvas = FigureCanvasAgg(yaw_figure())
    canvas.draw()
    gray = np.ascontiguousarray(np.asarray(canvas.buffer_rgba())[..., 0])
    det = MarkerDetector().detect(gray)
    assert det.ids.tolist() == [46] * len(YAWS)
    order = np.argsort(det.corners[:, :, 0].mean(1))  # panels left to right
    for yaw, c in zip(YAWS, det.corners[order], strict=True):
        top = (c[0] + c[1]) / 2 - c.mean(0)  # image y points down
        seen = np.degrees(np.arctan2(-top[1], top[0]))
        assert abs((seen - (90 + yaw) + 180) % 360 - 180) < 2.0


def test_markers_above_the_floor_without_calibration_given_the_camera_position(rng, tmp_path):
    """5 cm markers, no calibration, the camera's optical centre measured: the floor homography
    meets the targets; the centre 10 cm off moves poses by δ·h / C_z (1.8 mm here), no more."""
    cal, pose = camera(tilt=np.radians(5))
    cam = SyntheticCamera(cal, pose, scene(), seed=61)
    truths = [random_poses(rng, 6) for _ in range(10)]
    dets = [MarkerDetector().detect(cam.render(list(range(6)), t)) for t in truths]
    for offset in ((0.0, 0.0, 0.0), (0.1, 0.0, 0.0)):
        centre = pose.centre + np.array(offset)
        pos, head = [], []
        for d, truth in zip(dets, truths, strict=True):
            fix = locate_floor(d, anchors(), None, centre)
            assert fix is not None
            r = robot_poses(d.select(set(range(6))), fix, None, SIZE, HEIGHT)
            assert len(r.ids) == 6 and (r.reproj_px < 0.5).all()
            for i, p in zip(r.ids.tolist(), r.poses, strict=True):
                pos.append(np.hypot(*(p[:2] - truth[i, :2])))
                head.append(abs((p[2] - truth[i, 2] + np.pi) % (2 * np.pi) - np.pi))
        bound = np.hypot(*offset[:2]) * HEIGHT / centre[2]
        assert np.percentile(pos, 99) <= 0.0015 + bound
        assert np.degrees(np.percentile(head, 99)) <= 2.0
    s = load_scenario(scenario_yaml(tmp_path / "c.yaml", None, height=HEIGHT))
    s.tracking.camera_position = tuple(float(v) for v in pose.centre)
    assert TrackerSetup.from_scenario(s).camera_position is not None
    s.tracking.camera_position = (1.0, 0.75, 0.08)
    with pytest.raises(InputError, match="tracking.camera_position: height 0.08 m"):
        TrackerSetup.from_scenario(s)
