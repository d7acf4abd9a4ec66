"""The noise edge: the stationary RMS of Θ − m the noise drives (`noise_rms`) and the smallest μ
at which peak |m| plus its expected extreme stays inside the Θ limit (`noise_bound`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formctl.stability.loop import NOISE_MAX_DEGREE, Loop


@dataclass(frozen=True)
class Noise:
    """What drives the fast contour's error besides m, per channel (v, ω): pose noise std
    [m, rad] (white per frame), velocity noise std per tick [m/s, rad/s], the frames' hold
    [ticks], the peak |m| [m/s, rad/s], the limit on |Θ| [m/s, rad/s] and the robot-ticks N
    of a run over which the detector looks for |Θ| beyond it."""

    pose: tuple[float, float]
    velocity: tuple[float, float]
    hold: int
    m_max: tuple[float, float]
    limit: tuple[float, float]
    samples: int

    @property
    def extreme(self) -> float:
        """√(2 ln N): the expected largest of N standard Gaussian samples, in σ."""
        return math.sqrt(2.0 * math.log(max(self.samples, 2)))

    def quiet(self) -> bool:
        return not any(self.pose) and not any(self.velocity)


Loops = tuple[Loop, Loop]  # the forward and the heading channel's


def noise_rms(mu: float, dt: float, loops: Loops, noise: Noise) -> tuple[float, float]:
    """Stationary RMS of Θ − m (v [m/s], ω [rad/s]) driven by the noise, for μ [s]; ``loops``:
    each channel's (`Loop.of` with its gain in F); 0 without noise, inf where unstable."""
    return noise_rms_many([mu], dt, loops, noise)[0]


def noise_rms_many(
    mu: Sequence[float], dt: float, loops: Loops, noise: Noise
) -> list[tuple[float, float]]:
    """`noise_rms` at each μ [s] of ``mu`` (one contour, one noise: e.g. every μ of a sweep),
    each loop's Lyapunov sums over the μ together (`Loop.rms_many`)."""
    g = [dt / m for m in mu]
    gains = np.array(g, dtype=float)
    # per channel, each noise's std and the loop's RMS per unit of it at every μ
    terms: list[list[tuple[float, list[float]]]] = []
    for c, loop in enumerate(loops):
        inputs = ((noise.pose[c], loop.pose, noise.hold), (noise.velocity[c], loop.wheel, 1))
        terms.append(
            [
                (std, loop.rms_many(gains, num, hold).tolist())
                for std, num, hold in inputs
                if std > 0
            ]
        )
    out = []
    for i in range(len(g)):
        sigma = []
        for c in range(2):
            var = 0.0
            for std, rms in terms[c]:
                var += (std * rms[i]) ** 2
            sigma.append(math.sqrt(var) if math.isfinite(var) else math.inf)
        out.append((sigma[0], sigma[1]))
    return out


def noise_bound(mu_min: float, dt: float, loops: Loops, noise: Noise) -> float:
    """Smallest μ ≥ ``mu_min`` (the root-locus edge) at which peak |m| + √(2 ln N)·σ_e stays
    inside the Θ limit in both channels (bisection in log μ to 0.1 %). μ_min itself when there
    is no noise or it does not bind 0.1 % above μ_min; inf when even μ = 10³ s leaves no room
    (|m| at the limit)."""
    if noise.quiet() or max(lp.degree for lp in loops) > NOISE_MAX_DEGREE:
        return mu_min
    if not math.isfinite(mu_min):
        return mu_min

    def inside(mu: float) -> bool:
        rms = noise_rms(mu, dt, loops, noise)
        return all(noise.m_max[c] + noise.extreme * rms[c] <= noise.limit[c] for c in range(2))

    lo = mu_min * 1.001  # at the root-locus edge itself the noise gain is unbounded
    if inside(lo):  # the noise does not bind within the tolerance: the root locus holds
        return mu_min
    hi = 2.0 * lo
    while not inside(hi):
        if hi > 1e3:
            return math.inf
        lo, hi = hi, 2.0 * hi
    while hi / lo > 1.001:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if inside(mid) else (mid, hi)
    return hi
