"""Filtered differentiators: estimates of ẋ from noisy measured poses (needed by eq. 12).

A backward difference of poses measured every tick is the raw derivative; noise of σ metres becomes
noise of √2·σ/dt m/s on it, far too much to feed the fast contour directly. The paper asks for
"differentiating blocks with filtration"; formctl offers a cascade of first-order low-pass stages
on the backward difference:

* ``difference`` — no filter (order 0);
* ``lowpass`` — one stage, time constant τ (order 1);
* ``tracking`` — two stages, critically damped: the discrete form of the second-order tracking
  differentiator z̈ = (x − z)/τ² − 2ż/τ, whose velocity estimate is ż (order 2).

Each stage is y_k = y_{k−1} + α (x_k − y_{k−1}) with α = 1 − exp(−dt/τ), exact for a held input and
valid for a varying dt (real-time ticks). `FirstOrderCascade` is also used to give the other side of
the comparison in (12) the same lag (see `formctl.controller`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from formctl.kinematics import wrap_angle

Array = NDArray[np.float64]

ORDER = {"difference": 0, "lowpass": 1, "tracking": 2}


class FirstOrderCascade:
    """``order`` first-order low-pass stages in series, applied elementwise.

    tau: time constant per batch variant, (B,) [s]; values filtered are (B, N).
    The first value initialises every stage (no start-up transient).
    """

    def __init__(self, order: int, tau: Array):
        self.order = order
        self.tau = np.asarray(tau, float)[:, None]
        self.stages: list[Array] = []
        self._dt = -1.0
        self._alpha = self.tau

    def step(self, x: Array, dt: float) -> Array:
        """Filter one sample x (B, N) taken dt [s] after the previous one; returns the output."""
        if self.order == 0:
            return x
        if not self.stages:
            self.stages = [np.array(x, copy=True) for _ in range(self.order)]
            return self.stages[-1]
        if dt != self._dt:  # real-time ticks vary; simulated ones don't
            self._dt = dt
            self._alpha = -np.expm1(-dt / self.tau)
        y = x
        for s in self.stages:
            s += self._alpha * (y - s)
            y = s
        return y


def body_velocity(prev: Array, now: Array, dt: float) -> tuple[Array, Array]:
    """Backward difference of two poses (B, N, 3), in the robot's frame.

    Returns (forward speed [m/s], heading rate [rad/s]), each (B, N): fᵀ(ψ_mid)·Δx/dt with ψ_mid
    the mean heading over the step (the chord direction of an arc). Δψ is wrapped, so headings
    need no unwrapping beforehand.
    """
    dpsi = wrap_angle(now[..., 2] - prev[..., 2])
    mid = prev[..., 2] + 0.5 * dpsi
    inv = 1.0 / dt
    v = ((now[..., 0] - prev[..., 0]) * np.cos(mid) + (now[..., 1] - prev[..., 1]) * np.sin(mid))
    return v * inv, dpsi * inv
