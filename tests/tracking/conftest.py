"""The synthetic arena of the tracker's targets: 1280×720 frames of a 2 × 1.5 m floor, 5 cm
markers (DICT_4X4_50) 5 cm up on the robots, four anchors 5 cm in from the corners."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cv2")  # the camera extra: pip install 'formctl[camera]'

from formctl.scenario import TrackingAnchor  # noqa: E402
from formctl.tracking.camera import Calibration, CameraPose
from formctl.tracking.floor import Anchors
from formctl.tracking.render import Scene, overhead_camera

ANCHORS = [(46, (0.05, 0.05)), (47, (1.95, 0.05)), (48, (1.95, 1.45)), (49, (0.05, 1.45))]
EDGE_ANCHORS = [*ANCHORS, (44, (1.0, 0.05)), (45, (1.0, 1.45))]
"""The corners and the middle of the long edges: anchors at two distances from the image
centre, which a wrong radial lens distortion cannot move alike."""
SIZE = 0.05
HEIGHT = 0.05


def anchors(which: list = ANCHORS) -> Anchors:
    return Anchors.from_config([TrackingAnchor(id=i, position=p) for i, p in which], SIZE)


def scene(which: list = ANCHORS, height: float = HEIGHT) -> Scene:
    return Scene(anchors(which), marker_size=SIZE, marker_height=height)


def camera(tilt: float = 0.0) -> tuple[Calibration, CameraPose]:
    return overhead_camera(1280, 720, scene(), tilt=tilt)


def random_poses(rng: np.random.Generator, n: int, min_gap: float = 0.1) -> np.ndarray:
    """n robot poses (n, 3) inside the arena, centres at least ``min_gap`` [m] apart (robots
    are 70 mm discs: closer ones would overlap)."""
    while True:
        p = np.column_stack(
            [rng.uniform(0.15, 1.85, n), rng.uniform(0.15, 1.35, n), rng.uniform(-np.pi, np.pi, n)]
        )
        d = np.hypot(*(p[:, None, :2] - p[None, :, :2]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        if d.min() > min_gap:
            return p


def scenario_yaml(
    path: Path,
    calibration: Path | None,
    robots: int = 3,
    which: list = ANCHORS,
    height: float | None = HEIGHT,
) -> Path:
    """A scenario file with the arena's tracking: section (robot i carries marker i + 1);
    ``height`` None leaves ``marker_height`` out."""
    lines = [
        "name: arena",
        f"formation: {{kind: column, robots: {robots}, spacing: 0.2}}",
        "robots:",
        *[f"  - {{tracker_id: {i + 1}}}" for i in range(robots)],
        "tracking:",
        f"  marker_size: {SIZE}",
        *([f"  marker_height: {height}"] if height is not None else []),
        *([f"  calibration: {calibration}"] if calibration else []),
        "  anchors:",
        *[f"    - {{id: {i}, position: [{p[0]}, {p[1]}]}}" for i, p in which],
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)
