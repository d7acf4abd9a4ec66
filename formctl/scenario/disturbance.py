"""The disturbance sections of a scenario: m_i(t) of model (1), per channel bias + steps + ramps
+ harmonics (a step is a load picked up at a given time; a ramp a battery running down)."""

from __future__ import annotations

import math

from pydantic import Field, NonNegativeFloat

from formctl.scenario.base import MAX_DISTURBANCE, per_robot
from formctl.scenario.base import Model as _Model


class Harmonic(_Model):
    """One term a·sin(2π f t + φ)."""

    amplitude: float = Field(
        ...,
        ge=-MAX_DISTURBANCE,
        le=MAX_DISTURBANCE,
        description="[m/s] for v, [rad/s] for omega; |a| ≤ 100 (100x an e-puck's top speed)",
    )
    frequency: NonNegativeFloat = Field(..., le=1e4, description="[Hz], ≤ 10 kHz")
    phase: float = Field(0.0, ge=-1e3, le=1e3, description="[rad]")


class Step(_Model):
    """A term a·H(t − time): zero before ``time``, ``amplitude`` from then on."""

    time: NonNegativeFloat = Field(..., le=1e6, description="when the step happens [s]")
    amplitude: float = Field(
        ..., ge=-MAX_DISTURBANCE, le=MAX_DISTURBANCE, description="height of the step; |a| ≤ 100"
    )


class Ramp(_Model):
    """A term rising linearly from 0 at ``start`` to ``amplitude`` at ``start + duration``,
    held after."""

    start: NonNegativeFloat = Field(..., le=1e6, description="when the ramp begins [s]")
    duration: float = Field(..., gt=0, le=1e6, description="how long it rises [s]")
    amplitude: float = Field(
        ..., ge=-MAX_DISTURBANCE, le=MAX_DISTURBANCE, description="final height; |a| ≤ 100"
    )


class ChannelDisturbance(_Model):
    """Disturbance on one control channel: bias + Σ steps + Σ ramps + Σ harmonics."""

    bias: float = Field(
        0.0,
        ge=-MAX_DISTURBANCE,
        le=MAX_DISTURBANCE,
        description="constant part [m/s] or [rad/s]; |bias| ≤ 100",
    )
    harmonics: list[Harmonic] = Field(default_factory=list, max_length=100)
    steps: list[Step] = Field(default_factory=list, max_length=100)
    ramps: list[Ramp] = Field(default_factory=list, max_length=100)

    def bound(self) -> float:
        """|m| ≤ |bias| + Σ|a| over harmonics, steps and ramps (eq. 2)."""
        terms: list[Harmonic | Step | Ramp] = [*self.harmonics, *self.steps, *self.ramps]
        return abs(self.bias) + sum(abs(h.amplitude) for h in terms)

    def rate_bound(self) -> float:
        """|ṁ| ≤ Σ 2π f |a| + Σ |a|/duration of ramps (eq. 2). Steps are left out: a step has
        no bounded rate, which is what makes it a test of re-adaptation, not of (2)."""
        waves = sum(2 * math.pi * h.frequency * abs(h.amplitude) for h in self.harmonics)
        return waves + sum(abs(r.amplitude) / r.duration for r in self.ramps)


class RobotDisturbance(_Model):
    """m_i(t) = [m_v, m_omega] of one robot."""

    v: ChannelDisturbance = Field(default_factory=ChannelDisturbance)
    omega: ChannelDisturbance = Field(default_factory=ChannelDisturbance)


#: What `DisturbanceConfig.for_robot` hands out for no entries (read only, built once).
_UNDISTURBED = RobotDisturbance()


class DisturbanceConfig(_Model):
    """Unknown disturbances m_i(t) of model (1): wheel slip, load, battery."""

    scale: NonNegativeFloat = Field(
        1.0, le=1e3, description="multiplier applied to every term; ≤ 1000"
    )
    robots: list[RobotDisturbance] = Field(
        default_factory=list,
        max_length=1000,
        description="one entry for all robots, or one per robot",
    )

    def for_robot(self, i: int) -> RobotDisturbance:
        return per_robot(self.robots, i, _UNDISTURBED)

    def bounds(self, n: int) -> list[dict[str, float]]:
        """Eq. (2) bounds per robot, scale applied: |m_v|, |m_ω|, |ṁ_v|, |ṁ_ω|."""
        out = []
        for i in range(n):
            d = self.for_robot(i)
            out.append(
                {
                    "m_v_max": self.scale * d.v.bound(),
                    "m_omega_max": self.scale * d.omega.bound(),
                    "dm_v_max": self.scale * d.v.rate_bound(),
                    "dm_omega_max": self.scale * d.omega.rate_bound(),
                }
            )
        return out
