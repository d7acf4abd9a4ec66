"""The floor frame from anchors, and robot poses from their marker corners.

Two ways to map image pixels to the floor, both fitted to every corner of every anchor seen
(≥ `MIN_ANCHORS` anchors lying flat at z = 0, at their measured positions):

* `locate_camera` — with a calibration: the camera's pose by PnP (planar IPPE start,
  Levenberg–Marquardt refinement), lens distortion included; pixels are then back-projected
  onto any horizontal plane z = h, so markers above the floor are located where they are;
* `fit_homography` — without one: the image → floor homography (8 parameters, least squares
  over the anchors' corners, then Levenberg–Marquardt). It maps the anchors' plane; a marker
  at height h > 0 needs the camera's optical centre C, measured: the ray through the marker
  meets the floor at q, and the marker lies at C + (q − C)(1 − h / C_z) over the floor (an
  error δ in C moves it by δ·h / C_z: 10 cm of error is 2 mm for a 5 cm marker 2.5 m below).
  It models no lens distortion (a distorting lens shows up in the self-check below).

Either gives a `FloorFix` that judges itself: ``rms_px``, the RMS distance between the anchors'
detected corners and where the fit puts their measured corners in the image [px], per anchor
in ``anchor_px``; and ``floor_mm``, the RMS distance on the floor between where the fit puts the
detected corners and their measured positions [mm]. A correct set-up leaves ~0.1 px (the
detector's corner noise); a wrong anchor position, yaw or lens model leaves more.

`robot_poses`: each robot marker's four corners are mapped onto the plane of the marker's
height z = h (a marker 5 cm up, seen 1.6 m away at 0.5 m off-axis, would sit about 1.6 cm off
were it taken for a floor point), then the marker square is fitted to them by a 2-D rigid
Procrustes fit: centre (x, y) and heading θ from all four corners.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from formctl.tracking.camera import Calibration, CameraPose, pixels_to_plane, project
from formctl.tracking.markers import Detections, corners_world

Array = NDArray[np.float64]

MIN_ANCHORS = 4
"""Anchors needed in view to fix the floor frame."""


@dataclass
class Anchors:
    """Anchor markers: ids (A,); centre (A, 2) [m]; up (A,) top-edge direction [rad]; size [m]."""

    ids: list[int]
    centre: Array
    up: Array
    size: float

    @classmethod
    def from_config(cls, anchors: list, size: float) -> Anchors:
        """From the scenario's ``tracking.anchors``: yaw in degrees counter-clockwise seen from
        above (from +z), 0: the marker's top edge faces +y, 90: it faces −x."""
        return cls(
            [a.id for a in anchors],
            np.array([a.position for a in anchors], float).reshape(-1, 2),
            np.pi / 2 + np.radians([a.yaw for a in anchors]),
            size,
        )

    def corners(self) -> Array:
        """World corners (A, 4, 3) [m]."""
        return corners_world(self.centre, self.up, self.size, 0.0)


@dataclass
class FloorFix:
    """The floor frame found from the anchors in one frame.

    pose: the camera's pose (calibrated), or None; homography: (3, 3) floor (x, y, 1) [m] →
    image (u, v, 1) [px] (no calibration), or None; rms_px: the anchors' reprojection RMS [px];
    anchor_px: the same per anchor id [px]; floor_mm: the anchors' RMS error on the floor [mm];
    centre: the camera's optical centre (3,) [m] as measured, for the homography off the floor.
    """

    pose: CameraPose | None
    rms_px: float
    anchors_seen: int
    floor_mm: float = 0.0
    anchor_px: dict[int, float] = field(default_factory=dict)
    homography: Array | None = None
    calibration: Calibration | None = None
    centre: Array | None = None

    def _shrink(self, z: float | Array) -> Array:
        """1 − z / C_z: how a point at height z [m] sits toward the camera from its ray's floor
        point (homography only; `ValueError` off the floor without a camera centre)."""
        z = np.asarray(z, float)
        if self.centre is None:
            if np.any(z != 0):
                raise ValueError("a homography maps the floor only without the camera's centre")
            return np.ones_like(z)
        return 1.0 - z / self.centre[2]

    def to_floor(self, pixels: Array, z: float = 0.0) -> Array:
        """Pixels (..., 2) → the world points (..., 2) [m] they show on the plane z [m]."""
        if self.homography is not None:
            px = np.asarray(pixels, float).reshape(-1, 1, 2)
            q = np.asarray(cv2.perspectiveTransform(px, np.linalg.inv(self.homography)), float)
            q = q.reshape(*np.shape(pixels)[:-1], 2)
            if z == 0:
                return q
            c = np.asarray(self.centre)[:2]
            return c + (q - c) * self._shrink(z)
        assert self.pose is not None and self.calibration is not None
        return pixels_to_plane(pixels, z, self.pose, self.calibration)[..., :2]

    def to_image(self, world: Array) -> Array:
        """World points (..., 3) [m] → pixels (..., 2)."""
        if self.homography is not None:
            w = np.asarray(world, float)
            q = w[..., :2]
            if np.any(w[..., 2] != 0):  # the floor point on the ray through each
                c = np.asarray(self.centre)[:2]
                q = c + (q - c) / self._shrink(w[..., 2])[..., None]
            px = cv2.perspectiveTransform(q.reshape(-1, 1, 2), self.homography)
            return np.asarray(px, float).reshape(*np.shape(world)[:-1], 2)
        assert self.pose is not None and self.calibration is not None
        return project(world, self.pose, self.calibration)

    @property
    def sd_m(self) -> float:
        """The floor frame's own contribution to a position's 2-D RMS error [m]: the anchors'
        per-corner scatter ``floor_mm`` shrunk by the redundancy of the fit, √(p / (n − p)) for
        p parameters (pose 6, homography 8) fitted to n = 8 coordinates per anchor."""
        p = 8 if self.homography is not None else 6
        n = 8 * self.anchors_seen
        return self.floor_mm / 1000.0 * float(np.sqrt(p / max(n - p, 1)))

    def judge(self, limit_px: float) -> str | None:
        """None when ``rms_px`` ≤ ``limit_px``; else one line naming the anchors and the error."""
        if self.rms_px <= limit_px:
            return None
        worst = sorted(self.anchor_px.items(), key=lambda kv: -kv[1])
        each = ", ".join(f"{i}: {e:.2f} px" for i, e in worst)
        return (
            f"the anchors fit the floor frame with a reprojection RMS of {self.rms_px:.2f} px "
            f"(floor error {self.floor_mm:.1f} mm), above tracking.max_anchor_px {limit_px:g} "
            f"(anchor {each})"
        )


def _seen(det: Detections, anchors: Anchors) -> tuple[list[int], Array, Array]:
    """The anchors of ``det`` that are in ``anchors``: their ids, world corners (K·4, 3) and
    detected corners (K·4, 2)."""
    index = {a: k for k, a in enumerate(anchors.ids)}
    det = det.select(set(index))
    rows = [index[i] for i in det.ids.tolist()]
    world = anchors.corners()[rows].reshape(-1, 3)
    return det.ids.tolist(), world, det.corners.reshape(-1, 2)


def _assess(fix: FloorFix, ids: list[int], world: Array, image: Array) -> FloorFix:
    """``fix`` with its self-check filled in from the anchors it was fitted to."""
    d_px = np.sum((fix.to_image(world) - image) ** 2, -1).reshape(-1, 4)
    d_m = np.sum((fix.to_floor(image, 0.0) - world[:, :2]) ** 2, -1)
    fix.rms_px = float(np.sqrt(d_px.mean()))
    fix.floor_mm = float(np.sqrt(np.mean(d_m)) * 1000.0)
    fix.anchor_px = {i: float(np.sqrt(e.mean())) for i, e in zip(ids, d_px, strict=True)}
    return fix


def locate_camera(det: Detections, anchors: Anchors, cal: Calibration) -> FloorFix | None:
    """Camera pose from the anchors in ``det``; None when fewer than `MIN_ANCHORS` are seen."""
    ids, world, image = _seen(det, anchors)
    if len(ids) < MIN_ANCHORS:
        return None
    ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(
        world, image, cal.camera_matrix, cal.distortion, flags=cv2.SOLVEPNP_IPPE
    )
    if not ok:
        return None
    best: tuple[float, Array, Array] | None = None
    for r0, t0 in zip(rvecs, tvecs, strict=True):
        r1, t1 = cv2.solvePnPRefineLM(world, image, cal.camera_matrix, cal.distortion, r0, t0)
        r, t = np.asarray(r1, np.float64), np.asarray(t1, np.float64)
        pose = CameraPose(r, t)
        if pose.centre[2] <= 0:  # the camera is above the floor
            continue
        err = float(np.sqrt(np.mean(np.sum((project(world, pose, cal) - image) ** 2, -1))))
        if best is None or err < best[0]:
            best = (err, r, t)
    if best is None:
        return None
    fix = FloorFix(CameraPose(best[1], best[2]), best[0], len(ids), calibration=cal)
    return _assess(fix, ids, world, image)


def fit_homography(
    det: Detections, anchors: Anchors, centre: ArrayLike | None = None
) -> FloorFix | None:
    """The floor → image homography from the anchors in ``det`` (no calibration); None when
    fewer than `MIN_ANCHORS` are seen or the fit is degenerate. ``centre``: the camera's
    optical centre (3,) [m], measured, for markers above the floor."""
    ids, world, image = _seen(det, anchors)
    if len(ids) < MIN_ANCHORS:
        return None
    h, _ = cv2.findHomography(world[:, :2], image, 0)
    if h is None or not np.isfinite(h).all() or abs(np.linalg.det(h)) < 1e-12:
        return None
    c = None if centre is None else np.asarray(centre, float).reshape(3)
    fix = FloorFix(None, 0.0, len(ids), homography=np.asarray(h, float), centre=c)
    return _assess(fix, ids, world, image)


def locate_floor(
    det: Detections, anchors: Anchors, cal: Calibration | None, centre: ArrayLike | None = None
) -> FloorFix | None:
    """`locate_camera` with a calibration, `fit_homography` (with the camera's measured
    ``centre``, if given) without one."""
    if cal is None:
        return fit_homography(det, anchors, centre)
    return locate_camera(det, anchors, cal)


@dataclass
class RobotFixes:
    """Poses of the robot markers in one frame: ids (K,); poses (K, 3) [m, m, rad];
    reprojection RMS (K,) [px] of the fitted square against the detected corners; sd (K,) the
    position's standard uncertainty [m] (`position_sd`); predicted (K,) bool: carried by the
    filter through a missed detection, not measured in this frame."""

    ids: NDArray[np.int64]
    poses: Array
    reproj_px: Array
    sd: Array = field(default_factory=lambda: np.zeros(0))
    predicted: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))

    def __post_init__(self) -> None:
        k = len(self.ids)
        if len(self.sd) != k:
            self.sd = np.zeros(k)
        if len(self.predicted) != k:
            self.predicted = np.zeros(k, bool)

    def take(self, keep: NDArray[np.bool_]) -> RobotFixes:
        """The fixes where ``keep`` (K,) is true."""
        return RobotFixes(
            self.ids[keep],
            self.poses[keep],
            self.reproj_px[keep],
            self.sd[keep],
            self.predicted[keep],
        )


def position_sd(fix: FloorFix, reproj_px: Array, side_px: Array, size: float) -> Array:
    """Expected 2-D RMS error of robot positions [m]: the floor frame's (`FloorFix.sd_m`) and
    the marker's own, added in quadrature. The marker's: its corners' fit residual
    ``reproj_px`` (K,) [px] is the corner scatter shrunk by √(5/8) (3 of 8 coordinates fitted),
    the centre of four corners has half of it, scaled to metres by the marker's ``size`` [m]
    over its side in the image ``side_px`` (K,) [px]."""
    per_px = size / np.maximum(np.asarray(side_px, float), 1e-9)
    marker = np.asarray(reproj_px, float) * np.sqrt(8 / 5) / 2 * per_px
    return np.sqrt(fix.sd_m**2 + marker**2)


def robot_poses(
    det: Detections, fix: FloorFix, cal: Calibration | None, size: float, height: float
) -> RobotFixes:
    """Poses of the markers in ``det`` (already limited to robot ids) on the plane z = height
    (``cal`` is the fix's own; kept for the call's shape, None in homography mode)."""
    k = len(det.ids)
    if k == 0:
        return RobotFixes(det.ids, np.zeros((0, 3)), np.zeros(0))
    world = fix.to_floor(det.corners, height)  # (K, 4, 2)
    # Local corner coordinates of a marker whose top edge faces +x (θ = 0), OpenCV order.
    h = size / 2.0
    local = np.array([[h, h], [h, -h], [-h, -h], [-h, h]])
    centre = world.mean(axis=1)  # the local corners' mean is 0
    d = world - centre[:, None, :]
    # Procrustes: θ maximises Σ d·R(θ)q → tan θ = Σ (q × d) / Σ (q · d)
    dot = np.einsum("kij,ij->k", d, local)
    cross = (local[None, :, 0] * d[..., 1] - local[None, :, 1] * d[..., 0]).sum(axis=1)
    theta = np.arctan2(cross, dot)
    poses = np.column_stack([centre, theta])
    fitted = corners_world(centre, theta, size, height)
    reproj = fix.to_image(fitted)
    rms = np.sqrt(np.mean(np.sum((reproj - det.corners) ** 2, -1), -1))
    side = np.linalg.norm(np.roll(det.corners, -1, axis=1) - det.corners, axis=-1).mean(-1)
    sd = position_sd(fix, rms, side, size)
    good = np.isfinite(poses).all(axis=1)
    return RobotFixes(det.ids, poses, rms, sd).take(good)
