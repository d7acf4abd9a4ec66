"""What the fitted plant leaves: the wheels' noise and the robots' lateral slip, each with its
95 % block-bootstrap interval.

Wheel noise. The plant adds to each wheel's speed a white noise of std σ [steps/s], one draw per
tick (`formctl.kernels.plant_tick`), so each wheel channel's residual r = ŷ − K·z is
mps·k·n_k plus, with a noisy pose stream, the differenced pose noise (e_{k+1} − e_k)/dt. With ρ
the residual in steps/s (divided by mps·k; for a body-channel fit k = √((K_v² + K_ω²)/2), the
RMS gain of a wheel's noise into a wheel channel), white pose noise adds q at lag 0 and −q/2 at
lag 1, the wheel noise σ² at lag 0 only, so

    σ² = c₀ + 2·c₁,  c_j = mean(ρ_k ρ_{k+j}),

which no pose noise biases. A pose stream that repeats or skips frames (``smooth``) is not
white: there σ is not estimated. What the model misses (a wrong efficiency, unmodelled
dynamics) is in the residual too, and so in σ: it is an upper estimate.

Slip. Model (1) moves a robot along its heading; a lateral velocity s (left of the heading) is
outside it and shows in the chord's part along the mid-tick normal (`Recording.lateral`): ŝ is
its mean over robots and ticks. It needs no excitation: it is there or not whatever the robots
are commanded.
"""

from __future__ import annotations

import math

import numpy as np

from formctl.identify.estimates import Estimate, Identified
from formctl.identify.prediction import delayed, lagged
from formctl.identify.recording import CHANNELS, Array, Recording
from formctl.identify.wheels import WHEELS, to_wheels


def residuals(rec: Recording, fit: Identified) -> tuple[Array, int]:
    """The wheel channels' residuals ρ (N, T − 1, 2) [steps/s] of the fitted plant, and the
    first tick that sees the command rather than the recording's start."""
    meas, cmd = rec.velocities(), rec.u[:, :-1]
    m = None if rec.m is None else 0.5 * (rec.m[:, :-1] + rec.m[:, 1:])
    wheels = set(fit.channels) == set(WHEELS)
    L2 = rec.axles()
    if wheels:
        meas, cmd = to_wheels(meas, L2), to_wheels(cmd, L2)
        m = None if m is None else to_wheels(m, L2)
    d = int(round(fit.delay_ticks.value))
    r = np.empty_like(meas)
    gains = []
    for j, name in enumerate(WHEELS if wheels else CHANNELS):
        c = fit.channels[name]
        z = delayed(lagged(cmd[..., j], c.tau.value, rec.dt), d)
        known = m[..., j] if m is not None else (c.bias.value if c.bias is not None else 0.0)
        r[..., j] = meas[..., j] - (c.efficiency.value * z - known)
        gains.append(c.efficiency.value)
    if not wheels:
        r = to_wheels(r, L2)
        k = math.sqrt((gains[0] ** 2 + gains[1] ** 2) / 2.0)
        gains = [k, k]
    rho = r / (rec.steps()[..., None] * np.maximum(np.array(gains), 1e-9))
    return rho, d + 1


def noise_of(
    rec: Recording, fit: Identified, resamples: int, seed: int, white: bool
) -> tuple[Estimate, Estimate | None, str | None]:
    """(slip [m/s], wheel noise [steps/s] or None, the reason it is None) of ``fit`` on
    ``rec``, intervals from ``resamples`` block-bootstrap draws (1 s blocks, seeded); ``white``:
    the pose stream has a frame per tick (not averaged over repeats)."""
    rho, skip = residuals(rec, fit)
    lat = rec.lateral()[:, skip:]
    rho = rho[:, skip:]
    ticks = lat.shape[1]
    c0 = (rho**2).sum(axis=(0, 2))  # per tick, summed over robots and wheels
    c1 = np.zeros(ticks)
    c1[:-1] = (rho[:, 1:] * rho[:, :-1]).sum(axis=(0, 2))
    s = lat.sum(axis=0)
    per_tick = float(rho.shape[0] * 2)

    def values(w: Array) -> tuple[float, float]:
        n = max(float(w.sum()), 1e-300)
        var = (float(c0 @ w) + 2.0 * float(c1 @ w)) / (n * per_tick)
        return float(s @ w) / (n * lat.shape[0]), math.sqrt(max(var, 0.0))

    slip0, sigma0 = values(np.ones(ticks))
    rng = np.random.default_rng([seed, 23])
    block = max(int(round(1.0 / rec.dt)), 1)
    starts = max(ticks - block + 1, 1)
    nblocks = math.ceil(ticks / block)
    draws = []
    for _ in range(resamples):
        w = np.zeros(ticks)
        for b in rng.integers(0, starts, nblocks):
            w[b : b + block] += 1.0
        draws.append(values(w))
    arr = np.array(draws)

    def interval(value: float, xs: Array) -> Estimate:
        lo, hi = np.percentile(xs, [2.5, 97.5])
        return Estimate(value, float(min(lo, value)), float(max(hi, value)))

    slip = interval(slip0, arr[:, 0])
    if not white:
        return slip, None, "the poses were averaged (--smooth): their noise is not white per tick"
    return slip, interval(sigma0, arr[:, 1]), None
