"""The ``drive:`` section of a scenario: the real-robot loop of `formctl drive` — protocol, pose
source, staleness, the watchdog's command timeout, link retries, acceleration limits and the
sanity checks on tracker poses. Command-line options override it. Re-exported by
`formctl.scenario`."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat, field_validator

from formctl.posix import native_path
from formctl.scenario.base import Model as _Model


class DriveConfig(_Model):
    """Options of the real-robot loop (`formctl drive`); command-line options override them."""

    model: Literal["epuck2", "epuck1"] = Field(
        default="epuck2", description="epuck2: binary advanced sercom v2; epuck1: ASCII commands"
    )
    poses: str = Field(
        default="odom", description="pose source: odom | udp://HOST:PORT | file:PATH | -"
    )
    truth: str | None = Field(
        default=None,
        description="ground truth for the metrics only: udp://HOST:PORT | file:PATH | - "
        "(None: the metrics use the control poses)",
    )
    allow: list[str] | None = Field(
        default=None, description="UDP sender addresses accepted (None: any)"
    )
    stale_after: PositiveFloat = Field(
        default=0.3, description="a pose older than this is lost [s]"
    )
    lost_abort: NonNegativeFloat = Field(
        default=1.0, description="poses may stay lost (robots stopped) this long, then abort [s]"
    )
    first_pose_timeout: PositiveFloat = Field(
        default=3.0, description="wait at most this long for every robot's first pose [s]"
    )
    cmd_timeout: PositiveFloat = Field(
        default=0.5, description="no fresh control output for this long: brake to zero [s]"
    )
    link_timeout: PositiveFloat = Field(default=0.1, description="wait for one reply [s]")
    retries: int = Field(default=2, ge=0, le=10, description="extra attempts after a bad reply")
    accel_v: PositiveFloat = Field(default=0.5, description="|dv/dt| limit [m/s^2]")
    accel_omega: PositiveFloat = Field(default=10.0, description="|dω/dt| limit [rad/s^2]")
    dry_run: bool = Field(default=False, description="send no motor command but zero speeds")
    arena: tuple[float, float, float, float] = Field(
        default=(-50.0, 50.0, -50.0, 50.0),
        description="[xmin, xmax, ymin, ymax] [m]: a tracker pose outside is rejected",
    )
    clock_window: float = Field(
        default=1.0,
        gt=0,
        allow_inf_nan=False,
        description="a tracker's t (Unix time) more than this from the host clock is rejected [s]",
    )
    speed_margin: float = Field(
        default=2.0,
        ge=1,
        le=100,
        description="a tracker pose jumping faster than this × the wheel limit is rejected",
    )
    jump_slack: float = Field(
        default=0.05, ge=0, le=10, description="tracker noise allowed on top of a jump [m]"
    )

    @field_validator("arena")
    @classmethod
    def _arena_box(cls, v: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        xmin, xmax, ymin, ymax = v
        if not all(abs(c) < 1e6 for c in v) or not (xmin < xmax and ymin < ymax):
            raise ValueError("expected [xmin, xmax, ymin, ymax] with xmin < xmax, ymin < ymax (m)")
        return v

    @field_validator("poses", "truth")
    @classmethod
    def _native_path(cls, v: str | None) -> str | None:
        """A relative path written on Windows (``calib\\camera.json``) with this system's
        separator (`formctl.posix.native_path`)."""
        return None if v is None else native_path(v)
