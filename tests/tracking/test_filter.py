"""The per-robot constant-velocity filter carries a robot through ≤ 3 missed frames, flagged
as predicted and counted apart, and never longer.

Numbers: at 0.1 m/s and 30 frames/s a robot moves 3.3 mm a frame, so holding its last pose
through three missed frames would be 10 mm off; the prediction at constant velocity is off by
the velocity's estimation error only (sub-millimetre after a few frames at ~0.1 mm of
measurement noise). A robot braking at e-puck's limit (0.5 m/s²) during the gap drifts
½·a·t² = 2.5 mm from it in 0.1 s, which the predicted sd must cover.
"""

from __future__ import annotations

import numpy as np

from formctl.tracking.filter import PoseFilter
from formctl.tracking.floor import RobotFixes
from formctl.tracking.frames import from_images
from formctl.tracking.render import Scene, SyntheticCamera
from formctl.tracking.run import run_tracker
from formctl.tracking.tracker import Tracker, TrackerSetup
from tests.tracking.conftest import HEIGHT, SIZE, anchors, camera

IDS = [1, 2, 3]
FPS = 30.0


def _truth(k: int) -> np.ndarray:
    """Robot 2 drives along +x at 0.1 m/s turning at 0.5 rad/s; 1 and 3 stand still."""
    t = k / FPS
    return np.array([[0.4, 0.4, 0.0], [0.6 + 0.1 * t, 0.75, 0.3 + 0.5 * t], [1.5, 1.1, 2.0]], float)


def _frames(occluded: set[int], n: int):
    cal, pose = camera()
    cam = SyntheticCamera(
        cal, pose, Scene(anchors(), marker_size=SIZE, marker_height=HEIGHT), seed=31
    )
    images = []
    for k in range(n):
        truth = _truth(k)
        x, y = truth[1, :2]
        cam.scene.occluders = (
            np.array([[x, y, 0.03, HEIGHT + 0.01]]) if k in occluded else np.zeros((0, 4))
        )
        images.append(cam.render(IDS, truth))
    return cal, images


def test_an_occluded_robot_is_predicted_for_three_frames_then_absent():
    occluded = {8, 9, 10, 11}
    cal, images = _frames(occluded, 13)
    setup = TrackerSetup(cal, anchors(), IDS, SIZE, HEIGHT, "DICT_4X4_50")
    out = []
    stats = run_tracker(
        from_images(images, fps=FPS), Tracker(setup), None, None, on_frame=out.append
    )
    sds = []
    for k, tf in enumerate(out):
        r = tf.robots
        got = dict(zip(r.ids.tolist(), range(len(r.ids)), strict=True))
        if k == 11:  # the fourth missed frame: no longer carried
            assert 2 not in got
            continue
        j = got[2]
        assert bool(r.predicted[j]) == (k in occluded)
        err = np.hypot(*(r.poses[j, :2] - _truth(k)[1, :2]))
        dth = abs((r.poses[j, 2] - _truth(k)[1, 2] + np.pi) % (2 * np.pi) - np.pi)
        assert err < 0.0015 and np.degrees(dth) < 2.0, (k, err, dth)
        if k in occluded:
            sds.append(r.sd[j])
    assert sds[0] < sds[1] < sds[2]  # the uncertainty grows with the gap
    assert stats.predicted == 3 and stats.poses == 13 * 3 - 4


def test_braking_during_the_gap_stays_within_the_predicted_uncertainty():
    f = PoseFilter(SIZE, max_gap=3)
    rng = np.random.default_rng(5)
    v, a = 0.13, -0.5  # e-puck's top speed; braking at drive's accel_v limit
    sd = 1e-4
    for k in range(10):
        t = k / FPS
        z = np.array([[v * t + rng.normal(0, sd / np.sqrt(2)), 0.0, 0.0]])
        f.step(t, RobotFixes(np.array([7]), z, np.zeros(1), np.array([sd])))
    t_last = 9 / FPS
    for g in range(1, 4):
        t = t_last + g / FPS
        out = f.step(t, RobotFixes(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0)))
        assert out.ids.tolist() == [7] and out.predicted.tolist() == [True]
        dt = t - t_last
        x_true = v * t + 0.5 * a * dt**2
        assert abs(out.poses[0, 0] - x_true) < out.sd[0]
    out = f.step(t_last + 4 / FPS, RobotFixes(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0)))
    assert len(out.ids) == 0


def test_without_prediction_a_missed_robot_is_absent_at_once():
    cal, images = _frames({3}, 4)
    setup = TrackerSetup(cal, anchors(), IDS, SIZE, HEIGHT, "DICT_4X4_50", predict_frames=0)
    out = []
    run_tracker(from_images(images, fps=FPS), Tracker(setup), None, None, on_frame=out.append)
    assert sorted(out[3].robots.ids.tolist()) == [1, 3]
