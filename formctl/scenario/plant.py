"""The ``plant:`` section of a scenario: what the robot does beyond model (1).

Model (1) is the controller's own model; a real e-puck adds a link delay between the command
and the wheels, a camera delay between the motion and the measured pose, motor lag, whole-step
command resolution, a loss of control efficiency and sideways slip. Every default is the ideal
plant (model (1) exactly, today's behaviour bit for bit); `formctl.plant` turns the section into
the batched arrays of the compiled kernels (`formctl.kernels`, section "Plant").

Signals that vary in time (efficiency k(t), slip) reuse the disturbance channel of
`formctl.scenario.disturbance`: bias + steps + ramps + harmonics.
"""

from __future__ import annotations

from pydantic import Field, NonNegativeFloat

from formctl.scenario.base import Model as _Model
from formctl.scenario.base import per_robot
from formctl.scenario.disturbance import ChannelDisturbance

#: Longest delay [s]: 10 s is 100x a Bluetooth link's worst latency; the ring buffer holds it.
MAX_DELAY = 10.0


class EfficiencyChannel(ChannelDisturbance):
    """k(t) of one channel or wheel: 1 (no loss) + steps + ramps + harmonics unless ``bias``
    says otherwise (``bias: 0.7``: 30 % lost for good)."""

    bias: float = Field(1.0, ge=0.0, le=10.0, description="constant part of k; 1 = no loss")


def _unit() -> EfficiencyChannel:
    return EfficiencyChannel()


class RobotEfficiency(_Model):
    """k(t) of one robot, applied as u_applied = k·u: on the channels (v, ω) of the command and
    on the wheels (left, right) after the conversion to wheel speeds. Each is a signal of
    `ChannelDisturbance` form whose bias defaults to 1 (no loss): ``bias: 0.7`` is a constant
    loss of 30 %, ``steps: [{time: 30, amplitude: -0.3}]`` a loss from t = 30 s, harmonics an
    oscillating one."""

    v: EfficiencyChannel = Field(default_factory=_unit)
    omega: EfficiencyChannel = Field(default_factory=_unit)
    left: EfficiencyChannel = Field(default_factory=_unit)
    right: EfficiencyChannel = Field(default_factory=_unit)

    def ideal(self) -> bool:
        return all(c == _unit() for c in (self.v, self.omega, self.left, self.right))


#: The defaults `PlantConfig.efficiency_for` and `slip_for` hand out (read only, like every
#: scenario model: formctl changes a scenario by copying it), built once rather than per robot.
_NO_LOSS = RobotEfficiency()
_NO_SLIP = ChannelDisturbance()


class PlantConfig(_Model):
    """The robot the controller was not designed for (defaults: the ideal plant, model (1))."""

    command_delay: NonNegativeFloat = Field(
        0.0,
        le=MAX_DELAY,
        description="transport delay from the controller's output to the wheels (link) [s], "
        "rounded to whole control ticks",
    )
    pose_delay: NonNegativeFloat = Field(
        0.0,
        le=MAX_DELAY,
        description="delay from the motion to the measured pose (camera, tracker) [s], rounded "
        "to whole control ticks; frames are taken at sensing.rate",
    )
    actuator_tau: NonNegativeFloat = Field(
        0.0, le=100.0, description="first-order lag of the wheel speeds [s]; 0: none"
    )
    wheel_quantum: NonNegativeFloat = Field(
        0.0,
        le=1e4,
        description="wheel-speed command resolution [steps/s] (e-puck: 1, integer steps/s); "
        "0: exact",
    )
    encoder_quantum: NonNegativeFloat = Field(
        0.0,
        le=1e4,
        description="odometry counter resolution [steps] (e-puck: 1) for the emulator's step "
        "counters; 0: exact (the simulator measures poses by camera, not odometry)",
    )
    wheel_noise: NonNegativeFloat = Field(
        0.0, le=1e4, description="std of a white noise on each wheel's speed, per tick [steps/s]"
    )
    efficiency: list[RobotEfficiency] = Field(
        default_factory=list,
        max_length=1000,
        description="loss of control efficiency: one entry for all robots, or one per robot",
    )
    slip: list[ChannelDisturbance] = Field(
        default_factory=list,
        max_length=1000,
        description="lateral velocity [m/s] (left of the heading), outside model (1): one entry "
        "for all robots, or one per robot",
    )

    def efficiency_for(self, i: int) -> RobotEfficiency:
        return per_robot(self.efficiency, i, _NO_LOSS)

    def slip_for(self, i: int) -> ChannelDisturbance:
        return per_robot(self.slip, i, _NO_SLIP)

    def ideal(self) -> bool:
        """Model (1) exactly: nothing for the plant kernels to do."""
        return (
            self.command_delay == 0.0
            and self.pose_delay == 0.0
            and self.actuator_tau == 0.0
            and self.wheel_quantum == 0.0
            and self.wheel_noise == 0.0
            and all(e.ideal() for e in self.efficiency)
            and all(c == ChannelDisturbance() for c in self.slip)
        )

    def delay_ticks(self, dt: float) -> tuple[int, int]:
        """(command, pose) delays in whole control ticks of dt [s]."""
        return int(round(self.command_delay / dt)), int(round(self.pose_delay / dt))
