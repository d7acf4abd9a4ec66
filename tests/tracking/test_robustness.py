"""Detection margins on the synthetic camera, against the targets: ≥ 95 % of robot markers
with 5 px of motion blur (a 22 px marker's cells are 3.7 px: the smear crosses more than one
cell), ≥ 90 % at 640×480 (5 cm markers ~14 px across, cells 2.4 px), and never a wrong pose
(a detection more than 5 mm from its truth). The blur smears the whole frame, anchors too (a
shaken camera, the worst case); the floor frame comes from a first sharp frame, as a fixed
camera has it from before the robots move, and is kept through frames that show too few
anchors. With OpenCV's defaults for error
correction (none for 4×4 markers at its default rate), cell margin and contour approximation
the same frames give 79 % and 90 % (tuned: 97 % and 100 %)."""

from __future__ import annotations

import numpy as np
import pytest

from formctl.tracking.frames import from_images
from formctl.tracking.render import Optics, Scene, SyntheticCamera, motion_kernel, overhead_camera
from formctl.tracking.tracker import Tracker, TrackerSetup
from tests.tracking.conftest import SIZE, anchors, random_poses

IDS = list(range(6))
DIRECTIONS = (0.0, 30.0, 45.0, 90.0, 120.0, 160.0)


def _rates(size: tuple[int, int], motion: float, frames: int, rng) -> tuple[float, int]:
    sc = Scene(anchors(), marker_size=SIZE, marker_height=0.0)
    cal, pose = overhead_camera(*size, sc)
    sharp = SyntheticCamera(cal, pose, sc, seed=39).render([], np.zeros((0, 3)))
    truths, images = [], [sharp]
    for k in range(frames):
        optics = Optics(motion_px=motion, motion_deg=DIRECTIONS[k % len(DIRECTIONS)])
        truth = random_poses(rng, 6)
        truths.append(truth)
        images.append(SyntheticCamera(cal, pose, sc, optics, seed=40 + k).render(IDS, truth))
    setup = TrackerSetup(None, anchors(), IDS, SIZE, 0.0, "DICT_4X4_50", predict_frames=0)
    tracker = Tracker(setup)
    good = wrong = 0
    source = from_images(images)
    assert tracker.process(next(source)).floor is not None
    for frame, truth in zip(source, truths, strict=True):
        tf = tracker.process(frame)
        for i, p in zip(tf.robots.ids.tolist(), tf.robots.poses, strict=True):
            if np.hypot(*(p[:2] - truth[i, :2])) < 0.005:
                good += 1
            else:
                wrong += 1
    return good / (6 * frames), wrong


def test_five_pixels_of_motion_blur(rng):
    rate, wrong = _rates((1280, 720), 5.0, 12, rng)
    assert rate >= 0.95 and wrong == 0


def test_640x480(rng):
    rate, wrong = _rates((640, 480), 0.0, 8, rng)
    assert rate >= 0.90 and wrong == 0


@pytest.mark.parametrize("length", [1.0, 4.5, 7.0])
def test_the_motion_kernel_is_a_normalised_smear_of_its_length(length):
    k = motion_kernel(length, 0.0)
    assert abs(k.sum() - 1.0) < 1e-5
    cols = k.sum(axis=0)
    spread = np.sqrt(np.sum(cols * (np.arange(len(cols)) - (len(cols) - 1) / 2) ** 2))
    assert abs(spread - length / np.sqrt(12)) < 0.15  # a uniform segment's std is L/√12
