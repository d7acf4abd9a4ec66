"""What an identification finds: each parameter with its 95 % interval, per channel fits, and the
``plant:`` section they mean."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Wheel noise below this [steps/s] is left out of the plant fragment (`Identified.plant`):
#: half the e-puck's command resolution of 1 step/s, whose rounding moves the wheels more.
WHEEL_NOISE_FLOOR = 0.5

#: Lateral slip below this [m/s] is left out of the plant fragment (`Identified.plant`):
#: 0.1 mm/s, 6 mm a minute.
SLIP_FLOOR = 1e-4


@dataclass
class Estimate:
    """A parameter's value with its 95 % bootstrap interval [low, high]."""

    value: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "low": self.low, "high": self.high}


@dataclass
class ChannelFit:
    """One channel's fit: lag τ [s], efficiency K, bias m̄ (None where m was known), the
    fit's R² and residual RMS [m/s or rad/s]."""

    tau: Estimate
    efficiency: Estimate
    bias: Estimate | None
    r2: float
    rms: float


@dataclass
class Identified:
    """The plant of a recording: command delay (ticks and seconds), per channel fits, the
    lateral slip [m/s] and the wheel noise [steps/s] (None where not estimated: ``notes`` says
    why)."""

    dt: float
    delay_ticks: Estimate
    channels: dict[str, ChannelFit]
    ticks: int
    robots: int
    known_m: bool
    excitation: dict[str, float] = field(default_factory=dict)
    slip: Estimate | None = None
    wheel_noise: Estimate | None = None
    notes: dict[str, str] = field(default_factory=dict)

    @property
    def tau(self) -> float:
        """One actuator_tau for the plant: the channels' lags weighted by their intervals'
        inverse squared widths (the plant has one lag for both wheels)."""
        vals, wts = [], []
        for c in self.channels.values():
            width = max(c.tau.high - c.tau.low, 1e-6)
            vals.append(c.tau.value)
            wts.append(1.0 / width**2)
        return float(np.average(vals, weights=wts))

    def plant(self) -> dict[str, Any]:
        """The ``plant:`` section these estimates mean (efficiency per body channel or per
        wheel); wheel noise and slip where their interval clears zero and they reach
        `WHEEL_NOISE_FLOOR` and `SLIP_FLOOR` (`formctl.identify.noise` estimates them)."""
        eff = {c: {"bias": round(f.efficiency.value, 4)} for c, f in self.channels.items()}
        out: dict[str, Any] = {
            "command_delay": round(self.delay_ticks.value * self.dt, 6),
            "actuator_tau": round(self.tau, 5),
            "efficiency": [eff],
        }
        n = self.wheel_noise
        if n is not None and n.low > 0 and n.value >= WHEEL_NOISE_FLOOR:
            out["wheel_noise"] = round(n.value, 2)
        s = self.slip
        if s is not None and (s.low > 0 or s.high < 0) and abs(s.value) >= SLIP_FLOOR:
            out["slip"] = [{"bias": round(s.value, 5)}]
        return out

    def as_dict(self) -> dict[str, Any]:
        return {
            "dt": self.dt,
            "ticks": self.ticks,
            "robots": self.robots,
            "disturbance": "known (subtracted)" if self.known_m else "unknown (bias fitted)",
            "command_delay_ticks": self.delay_ticks.as_dict(),
            "command_delay_s": {k: v * self.dt for k, v in self.delay_ticks.as_dict().items()},
            "channels": {
                c: {
                    "actuator_tau": f.tau.as_dict(),
                    "efficiency": f.efficiency.as_dict(),
                    "bias": None if f.bias is None else f.bias.as_dict(),
                    "r2": f.r2,
                    "rms": f.rms,
                }
                for c, f in self.channels.items()
            },
            "excitation": self.excitation,
            "slip": None if self.slip is None else self.slip.as_dict(),
            "wheel_noise": None if self.wheel_noise is None else self.wheel_noise.as_dict(),
            "notes": self.notes,
            "plant": self.plant(),
        }
