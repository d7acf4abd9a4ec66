"""Disturbances m_i(t) of model (1): bias plus harmonic terms per robot and channel.

    m_c(t) = scale · (bias_c + Σ_k a_k sin(2π f_k t + φ_k)),   c ∈ {v, ω}

Arrays carry the batch axis: B variants × N robots × 2 channels × K harmonics (robots with fewer
terms are padded with zero amplitude). Evaluation is one vectorised expression over any array of
times, so the simulator computes a whole block of ticks and substeps at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl import kernels
from formctl.scenario import DisturbanceConfig

Array = NDArray[Any]  # float arrays; shapes are in the docstrings


@dataclass
class Disturbance:
    """Batched harmonic disturbances.

    bias: (U, N, 2); amplitude, omega (= 2πf [rad/s]), phase: (U, N, 2, K) for the U distinct
    disturbances of the batch; index (B,): which one each variant sees (a μ sweep has U = 1).
    The global ``scale`` is folded into bias and amplitude.
    """

    bias: Array
    amplitude: Array
    omega: Array
    phase: Array
    index: NDArray[np.intp]

    @classmethod
    def build(cls, configs: list[DisturbanceConfig], robots: int) -> Disturbance:
        """One entry per batch variant."""
        k = 1
        for cfg in configs:
            for i in range(robots):
                d = cfg.for_robot(i)
                k = max(k, len(d.v.harmonics), len(d.omega.harmonics))
        b = len(configs)
        bias = np.zeros((b, robots, 2))
        amp = np.zeros((b, robots, 2, k))
        om = np.zeros((b, robots, 2, k))
        ph = np.zeros((b, robots, 2, k))
        for j, cfg in enumerate(configs):
            for i in range(robots):
                d = cfg.for_robot(i)
                for c, channel in enumerate((d.v, d.omega)):
                    bias[j, i, c] = cfg.scale * channel.bias
                    for h, term in enumerate(channel.harmonics):
                        amp[j, i, c, h] = cfg.scale * term.amplitude
                        om[j, i, c, h] = 2 * np.pi * term.frequency
                        ph[j, i, c, h] = term.phase
        flat = np.concatenate([a.reshape(b, -1) for a in (bias, amp, om, ph)], axis=1)
        _, first, index = np.unique(flat, axis=0, return_index=True, return_inverse=True)
        return cls(
            bias[first], amp[first], om[first], ph[first], np.asarray(index, np.intp).ravel()
        )

    def __call__(self, t: Array) -> Array:
        """m at times t: t of shape S → (*S, B, N, 2) [m/s, rad/s]."""
        t = np.asarray(t, float)[(...,) + (None,) * 4]
        waves = self.amplitude * np.sin(self.omega * t + self.phase)
        return (self.bias + waves.sum(axis=-1))[..., self.index, :, :]

    def block(self, t0: float, dt: float, offsets: Array, ticks: int) -> tuple[Array, Array]:
        """m at ``ticks`` ticks from t0 [s], at the offsets (S,) [s] inside each tick:
        (m_v, m_ω), each (T, S, U, N) — variant b sees row ``index[b]``. The values of
        `__call__`, computed by rotation."""
        b, n = self.bias.shape[:2]
        mv = np.empty((ticks, len(offsets), b, n))
        mw = np.empty_like(mv)
        kernels.harmonics(
            self.bias,
            self.amplitude,
            self.omega,
            self.phase,
            float(t0),
            float(dt),
            np.asarray(offsets, float),
            mv,
            mw,
        )
        return mv, mw

    def bounds(self) -> tuple[Array, Array]:
        """Eq. (2): (|m| max, |ṁ| max), each (B, N, 2)."""
        return (
            (np.abs(self.bias) + np.abs(self.amplitude).sum(-1))[self.index],
            (np.abs(self.amplitude) * self.omega).sum(-1)[self.index],
        )
