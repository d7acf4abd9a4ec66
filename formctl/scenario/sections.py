"""The scenario's small sections: the clock, the path, the formation, one robot's body, the pose
measurement, the success criteria and what `formctl evaluate` asks of a recording.

Units are SI throughout: metres, seconds, radians, hertz; wheel speeds in motor steps per second.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import (
    Field,
    NonNegativeFloat,
    PositiveFloat,
    field_validator,
    model_validator,
)

from formctl.scenario.base import (
    MAX_COORD_M,
    MAX_DURATION,
    MAX_EXTENT_M,
    MAX_PATH_M,
    MIN_DT,
)
from formctl.scenario.base import Model as _Model


class TimeConfig(_Model):
    """Simulation clock."""

    duration: PositiveFloat = Field(
        60.0, le=MAX_DURATION, description="length of the run [s]; at most 6 h"
    )
    dt: float = Field(
        0.01,
        ge=MIN_DT,
        le=10.0,
        description="control period [s]; 10 µs to 10 s (a denormal dt would mean 10^300 ticks)",
    )
    settle: NonNegativeFloat = Field(
        20.0, le=MAX_DURATION, description="start-up transient left out of the verdict [s]"
    )
    substeps: int = Field(
        2, ge=1, le=100, description="sub-intervals of a period on which m(t) is held"
    )

    @model_validator(mode="after")
    def _settle_inside(self) -> TimeConfig:
        if self.settle >= self.duration:
            raise ValueError(
                f"settle ({self.settle} s) must be shorter than duration ({self.duration} s)"
            )
        if self.dt * 2 > self.duration:
            raise ValueError(f"dt ({self.dt} s) leaves fewer than two ticks in {self.duration} s")
        return self

    @property
    def ticks(self) -> int:
        """Number of control periods in the run."""
        return int(round(self.duration / self.dt))


class TrajectoryConfig(_Model):
    """The prescribed path of the group and the target point's speed along it."""

    kind: Literal["sinusoid", "polyline", "spline"] = "sinusoid"
    amplitude: float = Field(
        0.2, ge=-MAX_COORD_M, le=MAX_COORD_M, description="sinusoid: lateral amplitude [m]"
    )
    wavelength: float = Field(
        2.0, ge=0.01, le=MAX_COORD_M, description="sinusoid: wavelength along x [m], ≥ 1 cm"
    )
    length: float = Field(
        6.0,
        ge=0.01,
        le=MAX_PATH_M,
        description="sinusoid: extent along x [m]; 1 cm to 200 m (one table row per mm of path)",
    )
    points: list[tuple[float, float]] | None = Field(
        None,
        max_length=10_000,
        description="polyline/spline: waypoints [[x, y], ...] [m], |x|, |y| ≤ 1000 m",
    )
    corner_radius: NonNegativeFloat = Field(
        0.1, le=MAX_COORD_M, description="polyline: radius of the arcs that round the corners [m]"
    )
    speed: PositiveFloat = Field(
        0.06, le=10.0, description="speed of the target point along the path [m/s]; ≤ 10 m/s"
    )

    def arc_length_bound(self) -> float:
        """An upper bound of the path's arc length [m] (sinusoid: length·√(1+(2πa/λ)²);
        polyline: the chords; spline: twice the chords, as `formctl.trajectory` samples it)."""
        if self.kind == "sinusoid":
            stretch = math.sqrt(1.0 + (2 * math.pi * self.amplitude / self.wavelength) ** 2)
            return self.length * stretch
        pts = self.points or []
        chord = sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))
        return chord * (2.0 if self.kind == "spline" else 1.0)

    @model_validator(mode="after")
    def _points_for_kind(self) -> TrajectoryConfig:
        if self.kind == "sinusoid":
            if self.points is not None:
                raise ValueError("points: a sinusoid takes amplitude/wavelength/length, not points")
        else:
            need = 2 if self.kind == "polyline" else 3
            pts = self.points or []
            if len(pts) < need:
                raise ValueError(
                    f"points: a {self.kind} needs at least {need} points, got {len(pts)}"
                )
            for a, b in zip(pts, pts[1:], strict=False):
                if a == b:
                    raise ValueError(f"points: repeated consecutive point {list(a)}")
            far = [p for p in pts if max(abs(p[0]), abs(p[1])) > MAX_COORD_M]
            if far:
                raise ValueError(f"points: {list(far[0])} is beyond ±{MAX_COORD_M:g} m")
        arc = self.arc_length_bound()
        if arc > MAX_PATH_M:
            what = "length" if self.kind == "sinusoid" else "points"
            raise ValueError(
                f"{what}: the path is up to {arc:.4g} m long, over the {MAX_PATH_M:g} m limit "
                "(its lookup table holds one row per millimetre)"
            )
        return self


class FormationConfig(_Model):
    """Arrangement of the followers relative to the leader (robot 0)."""

    kind: Literal["column", "line", "wedge", "custom"] = "column"
    robots: int = Field(3, ge=1, le=1000, description="number of robots, leader included, ≤ 1000")
    spacing: PositiveFloat = Field(
        0.2, le=10.0, description="distance between neighbours [m]; ≤ 10 m"
    )
    angle: float = Field(
        45.0, gt=0, lt=90, description="wedge: half-angle of the V behind the leader [deg]"
    )
    offsets: list[tuple[float, float]] | None = Field(
        None,
        max_length=999,
        description="custom: one [forward, left] offset per follower, leader frame [m]",
    )

    def extent(self) -> float:
        """An upper bound of the farthest robot's distance from the leader [m]."""
        if self.kind == "custom":
            return max((math.hypot(*o) for o in self.offsets or []), default=0.0)
        return (self.robots - 1) * self.spacing

    @model_validator(mode="after")
    def _offsets_for_kind(self) -> FormationConfig:
        if self.kind == "custom":
            if self.offsets is None or len(self.offsets) != self.robots - 1:
                got = 0 if self.offsets is None else len(self.offsets)
                raise ValueError(
                    f"offsets: a custom formation of {self.robots} robots needs "
                    f"{self.robots - 1} follower offsets, got {got}"
                )
        elif self.offsets is not None:
            raise ValueError(f"offsets: only a custom formation takes offsets, not {self.kind}")
        if self.extent() > MAX_EXTENT_M:
            what = "offsets" if self.kind == "custom" else "spacing"
            raise ValueError(
                f"{what}: the formation reaches {self.extent():.4g} m from the leader, over the "
                f"{MAX_EXTENT_M:g} m limit (the path table is extended by it at both ends)"
            )
        return self


class RobotConfig(_Model):
    """One robot's body and link; defaults are the e-puck2's."""

    initial: tuple[float, float, float] | None = Field(
        None,
        description="initial pose [x m, y m, psi rad]; default: on its reference; "
        "|x|, |y| ≤ 1000 m, |psi| ≤ 100 rad",
    )
    wheel_radius: float = Field(0.0205, ge=1e-3, le=1.0, description="wheel radius [m], 1 mm-1 m")
    axle: float = Field(
        0.053, ge=1e-3, le=10.0, description="distance between the wheels [m], 1 mm-10 m"
    )
    steps_per_rev: int = Field(
        1000, ge=1, le=1_000_000, description="motor steps per wheel revolution"
    )
    wheel_limit: PositiveFloat = Field(1000.0, le=1e6, description="|wheel speed| limit [steps/s]")
    port: str | None = Field(None, description="serial port or pyserial URL (formctl drive)")
    tracker_id: int | None = Field(None, description="marker id in the pose tracker's stream")

    @field_validator("initial")
    @classmethod
    def _initial_near(cls, value: Any) -> Any:
        if value is not None:
            x, y, psi = value
            if max(abs(x), abs(y)) > MAX_COORD_M or abs(psi) > 100.0:
                raise ValueError(f"{list(value)} is beyond ±{MAX_COORD_M:g} m or ±100 rad")
        return value


class SensingConfig(_Model):
    """Pose measurement: the navigation system (overhead camera) of the paper."""

    noise_xy: NonNegativeFloat = Field(0.0005, le=10.0, description="position noise std [m]")
    noise_psi: NonNegativeFloat = Field(0.003, le=10.0, description="heading noise std [rad]")
    rate: float | None = Field(
        None,
        ge=1e-3,
        le=1e6,
        description="measurement rate [Hz], 1 mHz-1 MHz; default: every control tick",
    )


class CriteriaConfig(_Model):
    """The paper's success criteria, evaluated in the steady regime t >= time.settle."""

    formation_error_pct: PositiveFloat = Field(
        5.0, le=1e4, description="max formation error [% of formation.spacing]"
    )
    path_deviation_m: PositiveFloat = Field(0.01, le=1e4, description="max path deviation [m]")


class EvaluateConfig(_Model):
    """What `formctl evaluate` asks of a recording before it gives a verdict: each robot needs a
    pose on at least ``coverage`` of the steady-regime ticks (t ≥ ``time.settle`` to
    ``time.duration``), else the verdict is UNVERIFIED with the reason. A run of ticks without
    a pose is bridged by linear interpolation only when it is at most ``max_gap_ticks`` long; a
    longer gap stays missing (NaN in the time series, left out of the metrics) and is
    reported."""

    coverage: float = Field(
        0.95,
        gt=0,
        le=1,
        description="fraction of the steady-regime ticks each robot needs a pose on for a "
        "verdict (below: UNVERIFIED)",
    )
    max_gap_ticks: int = Field(
        3,
        ge=0,
        le=1_000_000,
        description="longest run of ticks without a pose that is interpolated; a longer gap "
        "stays missing and is reported [ticks]",
    )
