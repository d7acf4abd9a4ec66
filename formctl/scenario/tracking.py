"""The ``tracking:`` section of a scenario: the overhead camera of `formctl track` — marker
dictionary and size, the anchors at known floor positions, the calibration file and the rate.
Re-exported by `formctl.scenario`."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat, field_validator

from formctl.posix import native_path
from formctl.scenario.base import Model as _Model

ARUCO_DICTIONARIES = Literal[
    "DICT_4X4_50",
    "DICT_4X4_100",
    "DICT_4X4_250",
    "DICT_4X4_1000",
    "DICT_5X5_50",
    "DICT_5X5_100",
    "DICT_5X5_250",
    "DICT_5X5_1000",
    "DICT_6X6_50",
    "DICT_6X6_100",
    "DICT_6X6_250",
    "DICT_6X6_1000",
    "DICT_7X7_50",
    "DICT_7X7_100",
    "DICT_7X7_250",
    "DICT_7X7_1000",
    "DICT_ARUCO_ORIGINAL",
    "DICT_APRILTAG_16h5",
    "DICT_APRILTAG_25h9",
    "DICT_APRILTAG_36h10",
    "DICT_APRILTAG_36h11",
]
"""Marker dictionaries of OpenCV's ``cv2.aruco`` (ArUco and AprilTag families)."""


class TrackingAnchor(_Model):
    """One anchor marker lying flat on the floor at a measured world position."""

    id: int = Field(..., ge=0, description="marker id")
    position: tuple[float, float] = Field(..., description="centre of the marker [x m, y m]")
    yaw: float = Field(
        0.0,
        description="rotation of the marker, counter-clockwise seen from above; 0: its top "
        "edge faces +y (reads upright with +x to the right), 90: it faces -x [deg]",
    )


class TrackingConfig(_Model):
    """The overhead camera tracker (`formctl track`): markers on the robots, anchors on the floor.

    Each robot carries a marker (id ``robots[i].tracker_id``, default i) at ``marker_height``
    above the floor, its top edge toward the robot's front; ≥ 4 anchors at known positions give
    the floor frame: the camera's pose with a ``calibration``, the floor homography without.
    """

    camera: str = Field("0", description="camera index (0, 1, …) or a video file")
    calibration: str | None = Field(
        None, description="intrinsics file written by `formctl track calibrate` (JSON)"
    )
    dictionary: ARUCO_DICTIONARIES = Field("DICT_4X4_50", description="marker dictionary")
    marker_size: PositiveFloat = Field(
        0.05, description="side of a robot marker's black square [m]"
    )
    marker_height: NonNegativeFloat | None = Field(
        None,
        description="height of the robot markers above the floor [m]; required with a "
        "calibration (no default fits both markers on a robot's top, ~5 cm, and flat ones: "
        "the wrong one costs tens of mm); without one the markers must lie in the anchors' "
        "plane and it is 0",
    )
    anchor_size: PositiveFloat | None = Field(
        None, description="side of an anchor marker's black square [m]; default marker_size"
    )
    anchors: list[TrackingAnchor] = Field(
        default_factory=list, description="floor markers at known positions (at least 4)"
    )
    rate: PositiveFloat | None = Field(
        None, description="frames processed per second at most; default every frame [Hz]"
    )
    camera_position: tuple[float, float, float] | None = Field(
        None,
        description="the camera's optical centre (the lens) measured in the world frame, x y "
        "over the floor and z its height [m]; needed without a calibration for markers above "
        "the floor (an error d in it moves poses by d * marker_height / z)",
    )
    predict_frames: int = Field(
        3,
        ge=0,
        le=10,
        description="consecutive missed frames a robot is predicted through (constant-velocity "
        "Kalman filter), flagged predicted; 0: a missed robot is absent at once",
    )
    max_anchor_px: PositiveFloat = Field(
        1.0,
        description="largest reprojection RMS of the anchors' corners the floor frame may "
        "have: above it `formctl track` refuses to start, and mid-run marks poses degraded [px]",
    )

    @field_validator("anchors")
    @classmethod
    def _distinct_anchor_ids(cls, value: list[TrackingAnchor]) -> list[TrackingAnchor]:
        ids = [a.id for a in value]
        if len(set(ids)) != len(ids):
            raise ValueError(f"anchor ids must be distinct, got {ids}")
        return value

    @field_validator("camera", "calibration")
    @classmethod
    def _native_path(cls, v: str | None) -> str | None:
        """A relative path written on Windows (``calib\\camera.json``) with this system's
        separator (`formctl.posix.native_path`)."""
        return None if v is None else native_path(v)
