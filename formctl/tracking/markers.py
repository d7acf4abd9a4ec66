"""Markers: the dictionary, the detector (every corner, sub-pixel refined), the geometry of a
marker's four corners in the world and its printable bitmap.

Corner precision decides everything downstream (a 5 cm marker spans ~22 px at 1280×720 over a
2 × 1.5 m arena): OpenCV's own sub-pixel refinement leaves ~0.2 px per corner on such markers,
so `refine_edges` then fits a straight line to each of the four outer edges of the black square
(8 sub-pixel edge crossings per edge, half-way between the black and white levels of each
profile, which a symmetric blur does not move) and intersects neighbouring lines: ~0.08 px on
the synthetic frames of the tests, for under a millisecond a frame.

A marker's *size* is the side of its black square [m] (OpenCV's convention); a white quiet zone
of at least one cell must surround it. Corners come in OpenCV's order: top-left, top-right,
bottom-right, bottom-left of the marker as printed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from formctl.errors import InputError

Array = NDArray[np.float64]


def dictionary(name: str) -> cv2.aruco.Dictionary:
    """The predefined dictionary ``name`` (e.g. ``DICT_4X4_50``, ``DICT_APRILTAG_36h11``)."""
    code = getattr(cv2.aruco, name, None)
    if not name.startswith("DICT_") or not isinstance(code, int):
        raise InputError(f"unknown marker dictionary {name!r}, e.g. DICT_4X4_50")
    return cv2.aruco.getPredefinedDictionary(code)


def dictionary_size(name: str) -> int:
    """Number of marker ids in dictionary ``name`` (ids 0 … size − 1)."""
    return int(dictionary(name).bytesList.shape[0])


def marker_cells(name: str) -> int:
    """Cells across one marker of ``name``, its black border included (4×4 → 6)."""
    return int(dictionary(name).markerSize) + 2


@dataclass
class Detections:
    """Markers found in one frame: ids (K,) int; corners (K, 4, 2) [px], OpenCV corner order."""

    ids: NDArray[np.int64]
    corners: Array

    def select(self, wanted: set[int]) -> Detections:
        """Only the markers whose id is in ``wanted`` and seen once (an id seen twice is
        ambiguous: which one is the robot?)."""
        ids = self.ids.tolist()
        keep = [k for k, i in enumerate(ids) if i in wanted and ids.count(i) == 1]
        return Detections(self.ids[keep], self.corners[keep])

    def repeated(self) -> list[int]:
        """Ids seen more than once in the frame."""
        ids = self.ids.tolist()
        return sorted({i for i in ids if ids.count(i) > 1})


class MarkerDetector:
    """``cv2.aruco.ArucoDetector`` tuned for small markers seen from above.

    Corners are refined to sub-pixel precision (``CORNER_REFINE_SUBPIX``, a 3-pixel window not
    shrunk for small markers), then by `refine_edges`. Each parameter set away from OpenCV's
    default is documented in docs/how-to/tracking.md, "Detection", with what it buys on the
    synthetic
    camera (5 px of motion blur: 79 → 97 % of markers read; 640×480: 90 → 100 %; no wrong id).
    """

    def __init__(self, name: str = "DICT_4X4_50") -> None:
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3
        params.relativeCornerRefinmentWinSize = 1.0  # OpenCV ≥ 4.9 caps the window at 0.3 cell
        params.cornerRefinementMaxIterations = 50
        params.cornerRefinementMinAccuracy = 0.01
        params.minMarkerPerimeterRate = 0.02  # down to ~13 px sides at 1280 px
        params.adaptiveThreshWinSizeMin = 5
        params.adaptiveThreshWinSizeMax = 25
        params.adaptiveThreshWinSizeStep = 10
        params.perspectiveRemovePixelPerCell = 8  # 4 misreads ~3 % of 20 px markers
        params.perspectiveRemoveIgnoredMarginPerCell = 0.3  # read cells' middles: blur, small
        params.polygonalApproxAccuracyRate = 0.05  # blurred corners round the contour off
        params.errorCorrectionRate = 1.0  # all the bits the dictionary can correct (4x4: 1)
        self.name = name
        self._detector = cv2.aruco.ArucoDetector(dictionary(name), params)

    def detect(self, gray: NDArray[np.uint8]) -> Detections:
        """Markers in a (H, W) uint8 grey frame."""
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return Detections(np.zeros(0, np.int64), np.zeros((0, 4, 2)))
        c = np.asarray(corners, np.float64).reshape(-1, 4, 2)
        return Detections(np.asarray(ids, np.int64).reshape(-1), refine_edges(gray, c, self.cells))

    @property
    def cells(self) -> int:
        return marker_cells(self.name)


_ALONG = np.linspace(0.15, 0.85, 8)
"""Where along an edge (fraction of its length) the crossings are measured: clear of corners."""
_ACROSS = np.linspace(-0.6, 0.6, 17)
"""Offsets across an edge of the profile samples [cells]: inside the 1-cell black border and
the 1-cell white quiet zone."""


def refine_edges(gray: NDArray[np.uint8], corners: Array, cells: int) -> Array:
    """Corners (K, 4, 2) [px] re-estimated as intersections of lines fitted to the four outer
    edges of each marker's black square in ``gray``; a marker whose fit fails keeps its own."""
    c = np.asarray(corners, float).reshape(-1, 4, 2)
    k = len(c)
    if k == 0:
        return c
    a, d = c, np.roll(c, -1, axis=1) - c  # edge e runs from corner e to corner e + 1
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    t = d / np.maximum(length, 1e-9)
    n = np.stack([t[..., 1], -t[..., 0]], -1)
    outward = np.sign(np.sum((a + d / 2 - c.mean(1, keepdims=True)) * n, -1, keepdims=True))
    n = n * outward
    cell = length / cells  # (K, 4, 1) px
    on_edge = a[:, :, None, :] + _ALONG[None, None, :, None] * d[:, :, None, :]  # (K, 4, S, 2)
    across = _ACROSS[None, None, :] * cell  # (K, 4, U) px
    pts = on_edge[:, :, :, None, :] + across[:, :, None, :, None] * n[:, :, None, None, :]
    flat = pts.reshape(1, -1, 2).astype(np.float32)
    prof = cv2.remap(gray, flat[..., 0], flat[..., 1], cv2.INTER_LINEAR, None, cv2.BORDER_REPLICATE)
    prof = prof.astype(float).reshape(k, 4, len(_ALONG), len(_ACROSS))
    half = (prof[..., :3].mean(-1, keepdims=True) + prof[..., -3:].mean(-1, keepdims=True)) / 2
    j = np.clip(np.argmax(prof >= half, axis=-1), 1, len(_ACROSS) - 1)  # first sample above
    p1 = np.take_along_axis(prof, j[..., None], -1)[..., 0]
    p0 = np.take_along_axis(prof, j[..., None] - 1, -1)[..., 0]
    frac = np.clip((half[..., 0] - p0) / np.maximum(p1 - p0, 1e-9), 0, 1)
    offset = (_ACROSS[j - 1] + frac * (_ACROSS[1] - _ACROSS[0])) * cell  # (K, 4, S) px
    edge_pts = on_edge + offset[..., None] * n[:, :, None, :]
    mean = edge_pts.mean(2)  # (K, 4, 2): a point of each edge line …
    q = edge_pts - mean[:, :, None, :]
    direction = np.linalg.eigh(np.einsum("kesi,kesj->keij", q, q))[1][..., 1]  # … its direction
    # corner e is where edge e − 1 meets edge e
    p_prev, d_prev = np.roll(mean, 1, 1), np.roll(direction, 1, 1)
    m = np.stack([d_prev, -direction], -1)
    ok = np.abs(np.linalg.det(m)) > 1e-6
    out = c.copy()
    sol = np.linalg.solve(m[ok], (mean - p_prev)[ok][..., None])[..., 0]
    out[ok] = p_prev[ok] + sol[..., :1] * d_prev[ok]
    moved = np.linalg.norm(out - c, axis=-1).max(-1) > 0.5 * cell[..., 0].min(-1)
    out[moved] = c[moved]  # a fit that wandered off by half a cell is not trusted
    return out


def corners_world(centre: Array, up: Array, size: float, z: float | Array = 0.0) -> Array:
    """World corners of square markers lying flat, in OpenCV's corner order.

    centre: (K, 2) [m]; up: (K,) direction of each marker's top edge [rad, from +x];
    size: side of the black square [m]; z: height(s) [m]. Returns (K, 4, 3) [m].
    """
    c = np.asarray(centre, float).reshape(-1, 2)
    u = np.stack([np.cos(up), np.sin(up)], -1).reshape(-1, 2)  # toward the top edge
    r = np.stack([u[:, 1], -u[:, 0]], -1)  # toward the right edge (viewed from above)
    h = size / 2.0
    signs = np.array([[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])  # (right, up)
    xy = c[:, None, :] + h * (signs[None, :, :1] * r[:, None, :] + signs[None, :, 1:] * u[:, None])
    zz = np.broadcast_to(np.asarray(z, float).reshape(-1, 1, 1), (len(c), 4, 1))
    return np.concatenate([xy, zz], axis=-1)


def marker_bitmap(name: str, marker_id: int, cell_px: int = 10, quiet_cells: int = 1) -> NDArray:
    """The printable image of one marker: (S, S) uint8, black square plus a white quiet zone of
    ``quiet_cells`` cells; S = (cells + 2·quiet_cells)·cell_px."""
    size = dictionary_size(name)
    if not 0 <= marker_id < size:
        raise InputError(f"marker id {marker_id} is not in {name} (ids 0-{size - 1})")
    cells = marker_cells(name)
    img = cv2.aruco.generateImageMarker(dictionary(name), marker_id, cells * cell_px, borderBits=1)
    pad = quiet_cells * cell_px
    return cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
