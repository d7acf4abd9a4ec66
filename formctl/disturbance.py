"""Disturbances m_i(t) of model (1): bias, steps, ramps and harmonic terms per robot and channel.

    m_c(t) = scale · (bias_c + Σ_k a_k sin(2π f_k t + φ_k) + Σ_j s_j H(t − t_j)
                      + Σ_l r_l clamp((t − t_l)/T_l, 0, 1)),   c ∈ {v, ω}

The same two-channel signal serves the plant's time-varying terms (`formctl.plant`: the
efficiency k(t), the lateral slip), built with `Disturbance.from_channels`.

Arrays carry the batch axis: B variants × N robots × 2 channels × K harmonics (robots with fewer
terms are padded with zero amplitude). Evaluation is one vectorised expression over any array of
times, so the simulator computes a whole block of ticks and substeps at once.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl import kernels
from formctl.loop.distinct import per_distinct
from formctl.scenario import ChannelDisturbance, DisturbanceConfig

Array = NDArray[Any]  # float arrays; shapes are in the docstrings


@dataclass
class Disturbance:
    """Batched disturbances.

    bias: (U, N, 2); amplitude, omega (= 2πf [rad/s]), phase: (U, N, 2, K) for the U distinct
    disturbances of the batch; index (B,): which one each variant sees (a μ sweep has U = 1).
    step_t, step_a: (U, N, 2, Ks) step times [s] and heights; ramp_t, ramp_len, ramp_a:
    (U, N, 2, Kr) ramp starts, durations [s] and heights (Ks = Kr = 0 without them).
    The global ``scale`` is folded into bias and amplitudes.
    """

    bias: Array
    amplitude: Array
    omega: Array
    phase: Array
    index: NDArray[np.intp]
    step_t: Array
    step_a: Array
    ramp_t: Array
    ramp_len: Array
    ramp_a: Array

    @classmethod
    def build(cls, configs: list[DisturbanceConfig], robots: int) -> Disturbance:
        """One entry per batch variant (variants holding the very same section, as a sweep's
        do, are built once)."""
        firsts, which = _first_of([id(c) for c in configs])  # each held in configs
        if len(firsts) < len(configs):
            one = cls.build([configs[j] for j in firsts], robots)
            return replace(one, index=one.index[which])
        return cls.from_channels(
            [[(c.for_robot(i).v, c.for_robot(i).omega) for i in range(robots)] for c in configs],
            [c.scale for c in configs],
        )

    @classmethod
    def from_channels(
        cls,
        channels: list[list[tuple[ChannelDisturbance, ChannelDisturbance]]],
        scale: list[float] | None = None,
    ) -> Disturbance:
        """channels[b][i]: the two channels of robot i in variant b; scale (B,) (default 1).

        Variants whose rows hold the very same channel objects at the same scale (a sweep's
        variants share their untouched sections) are built once; equal rows of distinct
        objects merge in the arrays' own de-duplication, so the result is the same."""
        scale = scale or [1.0] * len(channels)
        rows = per_distinct(channels, id, lambda row: tuple(id(ch) for pair in row for ch in pair))
        # the same objects at the same scale: one row
        firsts, which = _first_of(list(zip(scale, rows, strict=True)))
        if len(firsts) < len(channels):
            one = cls.from_channels([channels[j] for j in firsts], [scale[j] for j in firsts])
            return replace(one, index=one.index[which])
        b, robots = len(channels), len(channels[0])
        every = [ch for row in channels for pair in row for ch in pair]
        k = max([1, *(len(c.harmonics) for c in every)])
        ks = max([0, *(len(c.steps) for c in every)])
        kr = max([0, *(len(c.ramps) for c in every)])
        bias = np.zeros((b, robots, 2))
        amp, om, ph = (np.zeros((b, robots, 2, k)) for _ in range(3))
        st, sa = (np.zeros((b, robots, 2, ks)) for _ in range(2))
        rt, ra = (np.zeros((b, robots, 2, kr)) for _ in range(2))
        r_len = np.ones((b, robots, 2, kr))
        for j, row in enumerate(channels):
            for i, pair in enumerate(row):
                for c, channel in enumerate(pair):
                    bias[j, i, c] = scale[j] * channel.bias
                    for h, term in enumerate(channel.harmonics):
                        amp[j, i, c, h] = scale[j] * term.amplitude
                        om[j, i, c, h] = 2 * np.pi * term.frequency
                        ph[j, i, c, h] = term.phase
                    for h, step in enumerate(channel.steps):
                        st[j, i, c, h], sa[j, i, c, h] = step.time, scale[j] * step.amplitude
                    for h, ramp in enumerate(channel.ramps):
                        rt[j, i, c, h], r_len[j, i, c, h] = ramp.start, ramp.duration
                        ra[j, i, c, h] = scale[j] * ramp.amplitude
        parts = (bias, amp, om, ph, st, sa, rt, r_len, ra)
        flat = np.concatenate([a.reshape(b, -1) for a in parts], axis=1)
        _, first, index = np.unique(flat, axis=0, return_index=True, return_inverse=True)
        b_, a_, o_, p_, st_, sa_, rt_, rl_, ra_ = (a[first] for a in parts)
        idx = np.asarray(index, np.intp).ravel()
        return cls(b_, a_, o_, p_, idx, st_, sa_, rt_, rl_, ra_)

    @property
    def has_events(self) -> bool:
        """Whether any step or ramp term is present."""
        return bool(self.step_t.shape[-1] or self.ramp_t.shape[-1])

    def __call__(self, t: Array) -> Array:
        """m at times t: t of shape S → (*S, B, N, 2) [m/s, rad/s]."""
        t = np.asarray(t, float)[(...,) + (None,) * 4]
        waves = self.amplitude * np.sin(self.omega * t + self.phase)
        m = self.bias + waves.sum(axis=-1)
        if self.has_events:
            steps = np.where(t >= self.step_t, self.step_a, 0.0).sum(axis=-1)
            ramp = np.clip((t - self.ramp_t) / self.ramp_len, 0.0, 1.0)
            m = m + steps + (self.ramp_a * ramp).sum(axis=-1)
        return m[..., self.index, :, :]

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
            np.empty((2, len(offsets) + 1, *self.amplitude.shape)),
        )
        if self.has_events:
            args = (self.step_t, self.step_a, self.ramp_t, self.ramp_len, self.ramp_a)
            kernels.events(*args, float(t0), float(dt), np.asarray(offsets, float), mv, mw)
        return mv, mw

    def bounds(self) -> tuple[Array, Array]:
        """Eq. (2): (|m| max, |ṁ| max), each (B, N, 2); steps have no rate bound and are left
        out of the second."""
        top = np.abs(self.bias) + np.abs(self.amplitude).sum(-1)
        top = top + np.abs(self.step_a).sum(-1) + np.abs(self.ramp_a).sum(-1)
        rate = (np.abs(self.amplitude) * self.omega).sum(-1) + (
            np.abs(self.ramp_a) / self.ramp_len
        ).sum(-1)
        return top[self.index], rate[self.index]


def _first_of(keys: list[Any]) -> tuple[list[int], NDArray[np.intp]]:
    """Of equal keys, the first's position (in order of appearance), and for each key the
    number of its group: ``keys[firsts[which[j]]] == keys[j]``."""
    group: dict[Any, int] = {}
    firsts: list[int] = []
    which = []
    for j, key in enumerate(keys):
        k = group.setdefault(key, len(firsts))
        if k == len(firsts):
            firsts.append(j)
        which.append(k)
    return firsts, np.asarray(which, np.intp)
