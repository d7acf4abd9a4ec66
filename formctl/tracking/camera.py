"""The camera: its intrinsics (the calibration file `formctl track calibrate` writes), its pose
in the world, projection of world points and back-projection of pixels onto a horizontal plane.

The calibration file is JSON, its schema the pydantic model `CalibrationFile`
(``CalibrationFile.model_json_schema()`` is its JSON Schema; docs/how-to/tracking.md, "The
calibration
file", documents each field)::

    {"format": "formctl-calibration/1", "image_size": [1280, 720],
     "camera_matrix": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],
     "distortion": [k1, k2, p1, p2, k3], "rms_px": 0.21, "views": 24}

Pixels follow OpenCV: (0, 0) is the centre of the top-left pixel, x right, y down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from formctl.errors import InputError

Array = NDArray[np.float64]
FORMAT = "formctl-calibration/1"


class CalibrationFile(BaseModel):
    """The calibration file's contents (what `formctl track calibrate` writes; unknown keys are
    ignored, non-finite numbers refused)."""

    model_config = ConfigDict(extra="ignore", allow_inf_nan=False)

    format: Literal["formctl-calibration/1"] = Field(..., description="the format and version")
    image_size: tuple[int, int] = Field(
        ..., description="width, height of the frames it is for [px]; the tracker refuses others"
    )
    camera_matrix: tuple[
        tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]
    ] = Field(
        ...,
        description="intrinsics K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]: focal lengths and "
        "principal point [px], OpenCV's pixel convention",
    )
    distortion: list[float] = Field(
        ...,
        description="OpenCV's distortion coefficients, k1 k2 p1 p2 [k3 [k4 k5 k6 [s1-s4 "
        "[tx ty]]]]: 4, 5, 8, 12 or 14 values; zeros for an ideal lens",
    )
    rms_px: float = Field(0.0, ge=0, description="reprojection RMS of the calibration [px]")
    views: int = Field(0, ge=0, description="board views it was computed from")

    @field_validator("image_size")
    @classmethod
    def _positive(cls, value: tuple[int, int]) -> tuple[int, int]:
        if min(value) <= 0:
            raise ValueError("width and height must be positive")
        return value

    @field_validator("camera_matrix")
    @classmethod
    def _focal(cls, value: tuple) -> tuple:
        if not (value[0][0] > 0 and value[1][1] > 0):
            raise ValueError("focal lengths fx, fy must be positive")
        return value

    @field_validator("distortion")
    @classmethod
    def _count(cls, value: list[float]) -> list[float]:
        if len(value) not in (4, 5, 8, 12, 14):
            raise ValueError(f"{len(value)} values, expected 4, 5, 8, 12 or 14")
        return value


@dataclass
class Calibration:
    """Intrinsics: camera_matrix (3, 3) [px]; distortion (5,) OpenCV's (k1, k2, p1, p2, k3);
    image_size (width, height) [px]; rms_px: reprojection RMS of the calibration; views used."""

    camera_matrix: Array
    distortion: Array
    image_size: tuple[int, int]
    rms_px: float = 0.0
    views: int = 0

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "image_size": list(self.image_size),
            "camera_matrix": self.camera_matrix.tolist(),
            "distortion": self.distortion.tolist(),
            "rms_px": self.rms_px,
            "views": self.views,
        }

    def check_frame(self, width: int, height: int, where: str) -> None:
        """`InputError` unless frames of ``width``×``height`` are what this calibration is for."""
        if (width, height) != tuple(self.image_size):
            w, h = self.image_size
            raise InputError(
                f"{where}: frames are {width}x{height} but the calibration is for {w}x{h}; "
                "calibrate at the resolution you track with"
            )


def pinhole(width: int, height: int, focal_px: float) -> Calibration:
    """An ideal camera: square pixels, principal point at the image centre, no distortion."""
    k = np.array([[focal_px, 0, (width - 1) / 2], [0, focal_px, (height - 1) / 2], [0, 0, 1.0]])
    return Calibration(k, np.zeros(5), (width, height))


def read_calibration(path: str | Path) -> Calibration:
    """Load a calibration file; `InputError` with what to do when it is missing or malformed."""
    p = Path(path)
    if not p.is_file():
        raise InputError(
            f"calibration file {p} not found: calibrate with `formctl track calibrate --camera 0 "
            f"--out {p}` (a ChArUco board, `formctl track board`)"
        )
    try:
        doc = CalibrationFile.model_validate_json(p.read_bytes())
    except ValidationError as exc:
        e = exc.errors()[0]
        where = ".".join(str(x) for x in e["loc"]) or "the file"
        raise InputError(
            f"calibration file {p}: not a formctl calibration ({where}: {e['msg']})"
        ) from None
    except OSError as exc:
        raise InputError(f"calibration file {p}: cannot read it ({exc.strerror or exc})") from None
    return Calibration(
        np.array(doc.camera_matrix, float),
        np.array(doc.distortion, float),
        doc.image_size,
        doc.rms_px,
        doc.views,
    )


@dataclass
class CameraPose:
    """World → camera: X_cam = R X_world + t. rvec (3,) Rodrigues, tvec (3,) [m]."""

    rvec: Array
    tvec: Array
    R: Array = field(init=False)

    def __post_init__(self) -> None:
        self.rvec = np.asarray(self.rvec, float).reshape(3)
        self.tvec = np.asarray(self.tvec, float).reshape(3)
        self.R = np.asarray(cv2.Rodrigues(self.rvec)[0], float)

    @property
    def centre(self) -> Array:
        """Camera centre in the world (3,) [m]."""
        return -self.R.T @ self.tvec

    @classmethod
    def looking_down(
        cls, centre: tuple[float, float, float], yaw: float = 0.0, tilt: float = 0.0
    ) -> CameraPose:
        """A camera at ``centre`` [m] looking straight down, image x along world +x and image up
        along world +y when yaw = 0 [rad]; tilted by ``tilt`` [rad] about its own x axis."""
        # camera axes in world coordinates: x right, y down (image), z forward (optical axis)
        cy, sy = math.cos(yaw), math.sin(yaw)
        x_axis = np.array([cy, sy, 0.0])
        y_axis = np.array([sy, -cy, 0.0])
        z_axis = np.array([0.0, 0.0, -1.0])
        r_world = np.stack([x_axis, y_axis, z_axis])  # rows: camera axes in the world
        ct, st = math.cos(tilt), math.sin(tilt)
        r_tilt = np.array([[1, 0, 0], [0, ct, -st], [0, st, ct]])
        R = r_tilt @ r_world
        t = -R @ np.asarray(centre, float)
        return cls(cv2.Rodrigues(R)[0], t)


def project(points: Array, pose: CameraPose, cal: Calibration) -> Array:
    """World points (..., 3) [m] → pixels (..., 2), lens distortion included."""
    pts = np.asarray(points, float).reshape(-1, 3)
    px, _ = cv2.projectPoints(pts, pose.rvec, pose.tvec, cal.camera_matrix, cal.distortion)
    return np.asarray(px, float).reshape(*np.shape(points)[:-1], 2)


def pixels_to_plane(pixels: Array, z: float | Array, pose: CameraPose, cal: Calibration) -> Array:
    """Pixels (..., 2) → the points (..., 3) where their rays meet the plane(s) z [m].

    Distortion is removed first; rays parallel to the plane give NaN.
    """
    px = np.asarray(pixels, float).reshape(-1, 1, 2)
    norm = cv2.undistortPoints(px, cal.camera_matrix, cal.distortion).reshape(-1, 2)
    rays = pose.R.T @ np.column_stack([norm, np.ones(len(norm))]).T  # (3, M) in the world
    c = pose.centre
    zz = np.broadcast_to(np.asarray(z, float).reshape(-1), (len(norm),))
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(np.abs(rays[2]) > 1e-12, (zz - c[2]) / rays[2], np.nan)
    world = c[:, None] + rays * lam
    return world.T.reshape(*np.shape(pixels)[:-1], 3)
