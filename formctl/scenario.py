"""Scenario files: the pydantic model of one experiment, loading (YAML with file:line errors and
dotted overrides ``--set controller.mu=0.1``, both in `formctl.scenario_source`), dumping and the
JSON Schema export.

Every default of formctl lives in these models. Units are SI throughout: metres, seconds,
radians, hertz; wheel speeds in motor steps per second.

A problem in a file is reported as ``scenarios/x.yaml:12: controller.mu: Input should be greater
than 0``: the file, the line of the offending key, the dotted field path and the message. Unknown
keys are rejected (``extra="forbid"``) with a "did you mean" when a field name is close.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    Field,
    NonNegativeFloat,
    PositiveFloat,
    field_validator,
    model_validator,
)

from formctl.scenario_base import (
    MAX_COORD_M,
    MAX_DURATION,
    MAX_EXTENT_M,
    MAX_PATH_M,
    MIN_DT,
)
from formctl.scenario_base import Model as _Model
from formctl.scenario_base import at_least as _at_least
from formctl.scenario_disturbance import ChannelDisturbance as ChannelDisturbance
from formctl.scenario_disturbance import DisturbanceConfig
from formctl.scenario_disturbance import Harmonic as Harmonic
from formctl.scenario_disturbance import Ramp as Ramp
from formctl.scenario_disturbance import RobotDisturbance as RobotDisturbance
from formctl.scenario_disturbance import Step as Step
from formctl.scenario_drive import DriveConfig
from formctl.scenario_physics import CargoConfig as CargoConfig
from formctl.scenario_physics import FrictionPatch as FrictionPatch
from formctl.scenario_physics import PhysicsConfig
from formctl.scenario_physics import PhysicsRobot as PhysicsRobot
from formctl.scenario_plant import MAX_DELAY, PlantConfig
from formctl.scenario_plant import RobotEfficiency as RobotEfficiency
from formctl.scenario_source import ScenarioSource
from formctl.scenario_source import parse_yaml_value as parse_yaml_value  # public here too
from formctl.scenario_tracking import ARUCO_DICTIONARIES as ARUCO_DICTIONARIES
from formctl.scenario_tracking import TrackingAnchor as TrackingAnchor
from formctl.scenario_tracking import TrackingConfig

# --------------------------------------------------------------------------------------------
# Sections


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


class DifferentiatorConfig(_Model):
    """Filtered differentiator that estimates ẋ from measured poses (the paper's eq. 12 needs ẋ)."""

    kind: Literal["difference", "lowpass", "tracking"] = Field(
        "lowpass",
        description="difference: backward difference; lowpass: difference + first-order filter "
        "with time constant tau; tracking: second-order critically damped tracking filter with "
        "time constant tau",
    )
    tau: float = Field(0.03, ge=1e-6, le=1e3, description="filter time constant [s], 1 µs-1000 s")


#: A delay the predictor assumes [s], within the plant's bound.
Delay = Annotated[float, Field(ge=0.0, le=MAX_DELAY)]


class ControllerConfig(_Model):
    """The control law (6) with the adaptive contour (12)."""

    A: list[float] | list[list[float]] = Field(
        default_factory=lambda: [0.5, 0.5, 1.5],
        description="gain matrix of F = A(x_r - x): 3 diagonal values or a 3x3 matrix [1/s]",
    )
    mu: Annotated[PositiveFloat, AfterValidator(_at_least(1e-9, "s"))] = Field(
        0.05,
        le=1e3,
        description="small parameter of the fast contour (12) [s]; 1 ns-1000 s (1/mu is a gain)",
    )
    law: Literal["adaptive", "integral", "none"] = Field(
        "adaptive",
        description="what compensates m in the law (6): adaptive, the tuned vector Theta of "
        "(12); integral, integral action on the feedback part of F per body channel (v, omega) "
        "with gain ki; none, neither (the baseline)",
    )
    ki: float = Field(
        30.0,
        ge=0.0,
        le=1e6,
        description="law integral: gain of the integral action [1/s^2]; u gains "
        "ki * integral of f^T(x)(x_r - x) dt",
    )
    adaptive: bool = Field(
        True,
        exclude=True,
        description="false is the alias of law: none (the baseline without Theta); true "
        "leaves law as it is",
    )
    feedforward: bool = Field(
        True,
        description="add the reference velocity to F and steer the heading toward the desired "
        "planar velocity; false keeps the paper's literal F = A(x_r - x)",
    )
    differentiator: DifferentiatorConfig = Field(default_factory=DifferentiatorConfig)
    theta_limit: tuple[
        Annotated[float, Field(gt=0, le=1e6)], Annotated[float, Field(gt=0, le=1e6)]
    ] = Field(
        (0.5, 10.0),
        description="|Theta| beyond which the fast contour counts as diverged [m/s, rad/s]",
    )
    diverge_error: PositiveFloat = Field(
        1.0, le=1e4, description="tracking error beyond which a variant counts as diverged [m]"
    )
    predict: bool = Field(
        False,
        description="latency compensation (beyond the paper): carry the measured pose forward "
        "over plant.command_delay + plant.pose_delay with the commands already sent (a Smith "
        "predictor) before the law (6) and the tuning law (12) use it, the law's reference "
        "carried ahead over plant.command_delay to the same time",
    )
    predict_delay: tuple[Delay, Delay] | None = Field(
        None,
        description="predict: the [command, pose] delays the predictor assumes [s]; default "
        "plant.command_delay and plant.pose_delay (set it to judge a predictor whose "
        "delays are wrong: the real camera slower than the file says)",
    )

    @model_validator(mode="after")
    def _law_alias(self) -> ControllerConfig:
        """``adaptive: false`` names the baseline; ``adaptive`` then says whether Θ is in (6)."""
        if not self.adaptive and self.law == "adaptive":
            self.law = "none"
        self.adaptive = self.law == "adaptive"
        return self

    @field_validator("A")
    @classmethod
    def _A_shape(cls, value: Any) -> Any:
        flat = [a for r in value for a in (r if isinstance(r, list) else [r])]
        if any(abs(a) > 1e3 for a in flat):
            raise ValueError("gains must lie within ±1000 1/s")
        if len(value) == 3 and all(isinstance(a, float | int) for a in value):
            return value
        if len(value) == 3 and all(isinstance(r, list) and len(r) == 3 for r in value):
            return value
        raise ValueError("expected 3 diagonal values or a 3x3 matrix")

    def A_matrix(self) -> list[list[float]]:
        """A as a 3×3 nested list."""
        if isinstance(self.A[0], list):
            return [[float(x) for x in r] for r in self.A]
        d = [float(a) for a in self.A]
        return [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]]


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


_DEFAULT_ROBOT = RobotConfig()


class Scenario(_Model):
    """One experiment: trajectory, formation, robots, disturbances, controller, criteria."""

    name: str = Field("scenario", max_length=100, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the pose noise generator")
    description: str = Field("", max_length=10_000)
    time: TimeConfig = Field(default_factory=TimeConfig)
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig)
    formation: FormationConfig = Field(default_factory=FormationConfig)
    robots: list[RobotConfig] = Field(
        default_factory=list,
        max_length=1000,
        description="per-robot entries by index; missing ones use defaults",
    )
    disturbance: DisturbanceConfig = Field(default_factory=DisturbanceConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    sensing: SensingConfig = Field(default_factory=SensingConfig)
    criteria: CriteriaConfig = Field(default_factory=CriteriaConfig)
    evaluate: EvaluateConfig = Field(default_factory=EvaluateConfig)
    plant: PlantConfig = Field(default_factory=PlantConfig)
    drive: DriveConfig = Field(default_factory=DriveConfig)
    physics: PhysicsConfig = Field(default_factory=PhysicsConfig)
    tracking: TrackingConfig = Field(default_factory=TrackingConfig)

    @model_validator(mode="after")
    def _per_robot_lengths(self) -> Scenario:
        n = self.formation.robots
        if len(self.robots) > n:
            raise ValueError(f"robots: {len(self.robots)} entries for {n} robots")
        k = len(self.disturbance.robots)
        if k not in (0, 1, n):
            raise ValueError(
                f"disturbance.robots: {k} entries for {n} robots (give 1 for all, or {n})"
            )
        for name in ("efficiency", "slip"):
            k = len(getattr(self.plant, name))
            if k not in (0, 1, n):
                raise ValueError(
                    f"plant.{name}: {k} entries for {n} robots (give 1 for all, or {n})"
                )
        return self

    @model_validator(mode="after")
    def _physics_lengths(self) -> Scenario:
        n, k = self.formation.robots, len(self.physics.robots)
        if k not in (0, 1, n):
            raise ValueError(f"physics.robots: {k} entries for {n} robots (give 1 for all, or {n})")
        cargo = self.physics.cargo
        if cargo is not None and not -n <= cargo.robot < n:
            raise ValueError(f"physics.cargo.robot: {cargo.robot} is not one of {n} robots")
        return self

    def robot(self, i: int) -> RobotConfig:
        """Robot i's configuration (defaults where the file lists none: one instance for all,
        as scenarios are never changed in place; a batch asks 21 times a robot)."""
        return self.robots[i] if i < len(self.robots) else _DEFAULT_ROBOT


# --------------------------------------------------------------------------------------------
# Loading, dumping, schema


def load_scenario(path: str | Path | None = None, overrides: list[str] | None = None) -> Scenario:
    """Load, override and validate a scenario file (``None``: the built-in defaults)."""
    src = (
        ScenarioSource.from_file(path) if path is not None else ScenarioSource({}, "<defaults>", {})
    )
    for assignment in overrides or []:
        src.override(assignment)
    return src.validate(Scenario)


def dump_scenario(s: Scenario) -> str:
    """The resolved scenario as YAML (every field, defaults included)."""
    return yaml.safe_dump(s.model_dump(mode="json"), sort_keys=False, default_flow_style=None)


def json_schema() -> dict[str, Any]:
    """JSON Schema of the scenario format, for editors."""
    schema = Scenario.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "formctl scenario"
    return schema
