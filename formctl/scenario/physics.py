"""The ``physics:`` section of a scenario: the rigid-body e-pucks of ``--backend physics``
(`formctl.backends.physics`) and the physical disturbances they carry — floor slope, friction
patches, payloads, unequal wheels, cargo. Re-exported by `formctl.scenario`."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat, field_validator

from formctl.scenario.base import Model as _Model
from formctl.scenario.base import per_robot


class PhysicsRobot(_Model):
    """One robot's body on the physics backend, and the physical disturbances it carries."""

    mass: PositiveFloat = Field(
        0.13, description="whole robot, wheels included [kg] (e-puck2 about 130 g)"
    )
    friction: PositiveFloat | None = Field(
        None, description="wheel-floor sliding friction; default: the floor's"
    )
    payload_mass: NonNegativeFloat = Field(0.0, description="extra load carried [kg]")
    payload_offset: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.03),
        description="payload centre from the axle centre: [forward, left, up] [m]",
    )
    wheel_radius_error: tuple[float, float] = Field(
        (0.0, 0.0),
        description="relative error of the real wheel radii [left, right]: r_real = r(1 + e)",
    )

    @field_validator("wheel_radius_error")
    @classmethod
    def _small_error(cls, value: tuple[float, float]) -> tuple[float, float]:
        if any(abs(e) >= 0.5 for e in value):
            raise ValueError("each relative wheel radius error must lie in (-0.5, 0.5)")
        return value


class FrictionPatch(_Model):
    """A rectangle of the floor (a 0.5 mm mat) with its own friction."""

    center: tuple[float, float] = Field(..., description="[x, y] [m]")
    size: tuple[PositiveFloat, PositiveFloat] = Field(..., description="full extent [x, y] [m]")
    friction: PositiveFloat = Field(..., description="sliding friction of the patch")


class CargoConfig(_Model):
    """A box the group moves: dragged by one robot on a tether, or pushed ahead of one."""

    mode: Literal["tether", "push"] = Field(
        "tether", description="tether: dragged behind the robot; push: ahead of it"
    )
    robot: int = Field(-1, description="index of the robot that drags or pushes (-1: the last)")
    mass: PositiveFloat = Field(0.1, description="[kg]")
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = Field(
        (0.06, 0.06, 0.03), description="full extent [length, width, height] [m]"
    )
    friction: PositiveFloat = Field(0.3, description="box-floor sliding friction")
    length: PositiveFloat = Field(0.08, description="tether: rope length [m]")


#: What `PhysicsConfig.for_robot` hands out for no entries (read only, built once).
_NOMINAL = PhysicsRobot()


class PhysicsConfig(_Model):
    """The rigid-body backend (MuJoCo, `formctl.backends.physics`) and its physical
    disturbances; ignored by the kinematic simulator."""

    enabled: bool = Field(
        False, description="run on the physics backend unless --backend says otherwise"
    )
    timestep: PositiveFloat = Field(0.001, le=0.001, description="physics step [s] (<= 1 ms)")
    slope: float = Field(0.0, ge=0.0, lt=30.0, description="floor inclination [deg]")
    slope_direction: float = Field(
        0.0, description="downhill direction in the floor frame, from +x [deg]"
    )
    friction: PositiveFloat = Field(1.0, description="floor sliding friction")
    torque_limit: PositiveFloat = Field(
        0.01, description="motor torque limit at the wheel [N m] (an estimate for the e-puck)"
    )
    robots: list[PhysicsRobot] = Field(
        default_factory=list, description="one entry for all robots, or one per robot"
    )
    patches: list[FrictionPatch] = Field(default_factory=list)
    cargo: CargoConfig | None = None

    def for_robot(self, i: int) -> PhysicsRobot:
        return per_robot(self.robots, i, _NOMINAL)

    def disturbed(self) -> bool:
        """True when anything beyond a flat, uniform floor and nominal robots is asked for."""
        robots = any(
            r.friction is not None or r.payload_mass > 0 or any(r.wheel_radius_error)
            for r in self.robots
        )
        return bool(self.slope or self.patches or self.cargo is not None or robots)
