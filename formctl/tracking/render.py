"""A synthetic overhead camera: a grey frame of the arena with the anchors on the floor and each
robot's marker at its true pose, for tests with known truth, the benchmark and the emulator.

What it models, in order: perspective (pinhole; lens distortion applied by remapping when the
calibration has any), markers drawn by exact homographies and 4× supersampled area averaging
(anti-aliased edges), robot bodies as dark discs at the marker height, optional occluders
(dark discs at a height, e.g. a hand or a cable), optical blur (Gaussian, ``blur_px`` std), a
lighting gradient across the image (``gradient``: ±fraction of brightness from one side to the
other) and sensor noise (Gaussian, ``noise`` std in grey levels), then 8-bit quantisation.
Pure numpy/OpenCV; no display, no files.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from formctl.scenario import TrackingConfig
from formctl.tracking.camera import Calibration, CameraPose, pinhole, project
from formctl.tracking.floor import Anchors
from formctl.tracking.markers import corners_world, marker_bitmap, marker_cells

Array = NDArray[np.float64]
SUPERSAMPLE = 4
CELL_PX = 16
"""Pixels per marker cell of the bitmaps the renderer warps (sharper than any target)."""


@dataclass
class Scene:
    """What is in the arena: the floor rectangle origin (2,) and extent (2,) [m]; the anchors;
    the robot markers' dictionary, size [m] and height [m]; the robot body radius [m] (e-puck:
    35 mm); grey levels of background, floor, body; occluders (M, 4): x, y, radius, z [m]."""

    anchors: Anchors
    dictionary: str = "DICT_4X4_50"
    marker_size: float = 0.05
    marker_height: float = 0.05
    origin: tuple[float, float] = (0.0, 0.0)
    extent: tuple[float, float] = (2.0, 1.5)
    body_radius: float = 0.035
    background: float = 60.0
    floor: float = 150.0
    body: float = 45.0
    occluders: Array = field(default_factory=lambda: np.zeros((0, 4)))


@dataclass
class Optics:
    """Image degradations: blur std [px], noise std [grey levels], gradient [fraction];
    ``motion_px``: motion blur, a uniform smear of this length [px] along ``motion_deg`` (from
    image +x toward image +y), the whole frame at once (a camera shaken, or an exposure long
    against the robots' speed).

    ``noise_bank``: draw the sensor noise once (a frame's worth and `BANK_SLACK` more) and add a
    window of it at a random offset to each frame, instead of fresh noise per frame: ~20 ms less
    per 1280×720 frame, for live streams (`formctl emulate --camera`); the noise is then
    correlated between frames (shifted copies), so accuracy figures use fresh noise."""

    blur_px: float = 0.7
    noise: float = 3.0
    gradient: float = 0.25
    noise_bank: bool = False
    motion_px: float = 0.0
    motion_deg: float = 0.0


BANK_SLACK = 1 << 16
"""Offsets a noise bank's window can take [samples]."""


def scene_for(tracking: TrackingConfig) -> Scene:
    """The scene a scenario's ``tracking:`` section describes: its anchors, robot markers (flat
    on the floor when ``marker_height`` is unset, as the tracker then takes them), and a floor
    spanning the anchors (an anchor's side beyond their centres)."""
    a_size = tracking.anchor_size or tracking.marker_size
    anchors = Anchors.from_config(tracking.anchors, a_size)
    lo = anchors.centre.min(0) - a_size if len(tracking.anchors) else np.zeros(2)
    hi = anchors.centre.max(0) + a_size if len(tracking.anchors) else np.array([2.0, 1.5])
    return Scene(
        anchors,
        tracking.dictionary,
        tracking.marker_size,
        tracking.marker_height or 0.0,
        (float(lo[0]), float(lo[1])),
        (float(hi[0] - lo[0]), float(hi[1] - lo[1])),
    )


def overhead_camera(
    width: int, height: int, scene: Scene, margin: float = 0.08, tilt: float = 0.0
) -> tuple[Calibration, CameraPose]:
    """A pinhole camera over the arena, framing it with ``margin`` [m] around, its height chosen
    for a 60° horizontal field of view (like a common webcam); tilted by ``tilt`` [rad] about
    the image x axis, and moved so that its optical axis still meets the arena's centre."""
    ox, oy = scene.origin
    ex, ey = scene.extent
    f = (width / 2) / np.tan(np.radians(30))
    z = max((ex + 2 * margin) * f / width, (ey + 2 * margin) * f / height)
    z *= 1 + abs(np.tan(tilt))  # room for the perspective of a tilted view
    cal = pinhole(width, height, float(f))
    centre = np.array([ox + ex / 2, oy + ey / 2])
    pose = CameraPose.looking_down((float(centre[0]), float(centre[1]), float(z)), 0.0, tilt)
    axis = pose.R.T @ np.array([0.0, 0.0, 1.0])  # the optical axis in the world
    hit = pose.centre[:2] + axis[:2] * (-pose.centre[2] / axis[2])
    aim = pose.centre[:2] + centre - hit  # aim it at the arena's centre
    return cal, CameraPose.looking_down((float(aim[0]), float(aim[1]), float(z)), 0.0, tilt)


def motion_kernel(length: float, deg: float) -> NDArray[np.float32]:
    """A normalised line kernel of ``length`` [px] along ``deg`` (supersampled 8× for sub-pixel
    lengths and angles)."""
    n = int(np.ceil(length)) | 1
    n += 2
    ss = 8
    big = np.zeros((n * ss, n * ss), np.float32)
    c = (n * ss - 1) / 2
    a = np.radians(deg)
    half = length * ss / 2
    p0 = (c - half * np.cos(a), c - half * np.sin(a))
    p1 = (c + half * np.cos(a), c + half * np.sin(a))
    cv2.line(
        big,
        tuple(int(round(v * 16)) for v in p0),
        tuple(int(round(v * 16)) for v in p1),
        1.0,
        thickness=1,
        lineType=cv2.LINE_AA,
        shift=4,
    )
    k = cv2.resize(big, (n, n), interpolation=cv2.INTER_AREA)
    return np.asarray(k / k.sum(), np.float32)


class SyntheticCamera:
    """Renders (H, W) uint8 frames of ``scene`` seen by a camera (``cal``, ``pose``)."""

    def __init__(
        self,
        cal: Calibration,
        pose: CameraPose,
        scene: Scene,
        optics: Optics | None = None,
        seed: int = 0,
    ) -> None:
        self.cal, self.pose, self.scene = cal, pose, scene
        self.optics = optics or Optics()
        self._rng = np.random.default_rng(seed)
        w, h = cal.image_size
        self._ideal = Calibration(cal.camera_matrix.copy(), np.zeros(5), cal.image_size)
        self._bitmaps: dict[int, NDArray[np.float32]] = {}
        self._cells = marker_cells(scene.dictionary)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        g = self.optics.gradient
        self._light = (1 - g + 2 * g * (0.7 * xx / w + 0.3 * yy / h)).astype(np.float32)
        self._maps = self._distortion_maps() if np.any(cal.distortion) else None
        self._bank = (
            self._rng.standard_normal(w * h + BANK_SLACK, dtype=np.float32) * self.optics.noise
            if self.optics.noise_bank and self.optics.noise > 0
            else None
        )

    def _distortion_maps(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """For each pixel of the distorted frame, where it lies in the ideal (pinhole) frame."""
        w, h = self.cal.image_size
        k = self.cal.camera_matrix
        yy, xx = np.mgrid[0:h, 0:w]
        pts = np.stack([xx, yy], -1).reshape(-1, 1, 2).astype(np.float64)
        und = cv2.undistortPoints(pts, k, self.cal.distortion, P=k)
        und32 = np.asarray(und, np.float32).reshape(h, w, 2)
        return und32[..., 0].copy(), und32[..., 1].copy()

    def _bitmap(self, marker_id: int) -> NDArray[np.float32]:
        if marker_id not in self._bitmaps:
            bm = marker_bitmap(self.scene.dictionary, marker_id, CELL_PX, quiet_cells=1)
            self._bitmaps[marker_id] = bm.astype(np.float32)
        return self._bitmaps[marker_id]

    def _px(self, world: Array) -> Array:
        return project(world, self.pose, self._ideal)

    def _warp(self, img: NDArray[np.float32], tex: NDArray[np.float32], quad: Array) -> None:
        """Paint texture ``tex`` (S, S) onto ``img`` where its corners land at ``quad`` (4, 2)."""
        h_img, w_img = img.shape
        x0, y0 = np.floor(quad.min(0)).astype(int) - 1
        x1, y1 = np.ceil(quad.max(0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w_img), min(y1, h_img)
        if x1 <= x0 or y1 <= y0:
            return
        th, tw = tex.shape
        src = np.array([[-0.5, -0.5], [tw - 0.5, -0.5], [tw - 0.5, th - 0.5], [-0.5, th - 0.5]])
        ss = SUPERSAMPLE
        dst = ss * (quad - [x0, y0] + 0.5) - 0.5  # ROI pixel coords → supersampled coords
        hm = cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32))
        size = ((x1 - x0) * ss, (y1 - y0) * ss)
        warped = cv2.warpPerspective(tex, hm, size, flags=cv2.INTER_LINEAR, borderValue=0.0)
        cover = cv2.warpPerspective(
            np.ones_like(tex), hm, size, flags=cv2.INTER_LINEAR, borderValue=0.0
        )
        down = (x1 - x0, y1 - y0)
        warped = cv2.resize(warped, down, interpolation=cv2.INTER_AREA)
        cover = cv2.resize(cover, down, interpolation=cv2.INTER_AREA)
        roi = img[y0:y1, x0:x1]
        roi *= 1.0 - cover
        roi += warped

    def _disc(self, img: NDArray[np.float32], x: float, y: float, r: float, z: float, v: float):
        a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        ring = np.column_stack([x + r * np.cos(a), y + r * np.sin(a), np.full_like(a, z)])
        pts = np.round(self._px(ring) * 16).astype(np.int32)
        cv2.fillPoly(img, [pts], float(v), lineType=cv2.LINE_AA, shift=4)

    def _marker(self, img: NDArray[np.float32], mid: int, centre, up, size, z) -> None:
        tex = self._bitmap(mid)
        full = size * (self._cells + 2) / self._cells  # black square + quiet zone
        quad = self._px(corners_world(np.reshape(centre, (1, 2)), np.array([up]), full, z)[0])
        self._warp(img, tex, quad)

    def render(self, ids: list[int], poses: Array) -> NDArray[np.uint8]:
        """The frame with robot markers ``ids`` at true ``poses`` (N, 3) [m, m, rad]."""
        sc = self.scene
        w, h = self.cal.image_size
        img = np.full((h, w), sc.background, np.float32)
        ox, oy = sc.origin
        ex, ey = sc.extent
        floor = np.array([[ox, oy, 0], [ox + ex, oy, 0], [ox + ex, oy + ey, 0], [ox, oy + ey, 0]])
        pts = np.round(self._px(floor) * 16).astype(np.int32)
        cv2.fillPoly(img, [pts], float(sc.floor), lineType=cv2.LINE_AA, shift=4)
        a = sc.anchors
        for k, aid in enumerate(a.ids):
            self._marker(img, aid, a.centre[k], a.up[k], a.size, 0.0)
        for rid, (x, y, th) in zip(ids, np.asarray(poses, float).reshape(-1, 3), strict=True):
            self._disc(img, x, y, sc.body_radius, sc.marker_height, sc.body)
            self._marker(img, rid, (x, y), th, sc.marker_size, sc.marker_height)
        for x, y, r, z in sc.occluders:
            self._disc(img, x, y, r, z, sc.body)
        return self._finish(img)

    def _finish(self, img: NDArray[np.float32]) -> NDArray[np.uint8]:
        o = self.optics
        if self._maps is not None:
            img = np.asarray(cv2.remap(img, *self._maps, cv2.INTER_LINEAR), np.float32)
        if o.blur_px > 0:
            img = np.asarray(cv2.GaussianBlur(img, (0, 0), o.blur_px), np.float32)
        if o.motion_px > 0:
            img = np.asarray(cv2.filter2D(img, -1, motion_kernel(o.motion_px, o.motion_deg)))
        img *= self._light
        if self._bank is not None:
            at = int(self._rng.integers(BANK_SLACK))
            img += self._bank[at : at + img.size].reshape(img.shape)
        elif o.noise > 0:
            img += o.noise * self._rng.standard_normal(img.shape, dtype=np.float32)
        return np.clip(img + 0.5, 0, 255).astype(np.uint8)

    def render_plane(self, texture: NDArray[np.uint8], corners: Array) -> NDArray[np.uint8]:
        """A frame of a flat texture (a calibration board) whose corners (top-left, top-right,
        bottom-right, bottom-left) are at world points ``corners`` (4, 3) [m], on background."""
        w, h = self.cal.image_size
        img = np.full((h, w), self.scene.background, np.float32)
        self._warp(img, texture.astype(np.float32), self._px(np.asarray(corners, float)))
        return self._finish(img)
