"""Where the discrete fast contour (12) stops working: its root locus, and its sensor noise.

With Euler steps of dt, a differentiator of n first-order stages (pole a = e^{−dt/τ}), D ticks
of latency (command + pose delay) and a first-order motor lag (pole b = e^{−dt/τ_a}; a tick at
the lag's mean speed gives the zero (1 − β)z + β − b, β = (τ_a/dt)(1 − b)), the error
e = Θ − m of one channel obeys, with g = dt/μ,

    c(z)·e = g·(1 − a)^n·z^n·[ −(z − 1)·z^D·(z − b)/dt · ν  −  z^{D_c}·(z − b) · w ]
    c(z) = (z − 1)·(z − a)^n·(z − b)·z^D + g·(1 − a)^n·z^n·((1 − β)z + β − b)

where ν is the pose noise (white, std σ_xy [m] for the forward channel — the measured speed is
the pose difference projected on the heading — and σ_ψ [rad] for the heading rate), which the
differentiator turns into a rate, and w a velocity noise on the wheels held for a tick (the
wheel noise, and the rounding to whole steps: uniform, std q/√12), in [m/s] or [rad/s].

Two edges follow:

* **the root locus** (`stability_bound`): the smallest μ with every root of c(z) inside the
  unit circle; without filter, delay or lag μ_min = dt/2;
* **the noise** (`noise_bound`): near that edge the loop amplifies the noise without limit;
  formctl marks a variant diverged when |Θ| passes ``controller.theta_limit``, so the practical
  edge is the smallest μ at which the peak |m| plus the expected extreme of the noise-driven
  error, √(2 ln N)·σ_e over the N robot-ticks of a run (Gaussian extremes; an upper estimate,
  since neighbouring ticks are correlated), stays inside the limit in both channels.

`formctl.plant.mu_bound` applies both to a scenario. docs/plant.md sets them against measured
edges.

Past the root-locus edge a run does not always trip the divergence detector: with a delay in
the loop the growing oscillation of Θ meets the wheel-speed saturation, which bounds it, and
the run finishes in a **limit cycle** — |Θ_ω − m_ω| swings by 4–10 rad/s, its RMS 2–4 rad/s
(column3 with 2–10 ticks of command delay), while every run inside the edge stays below
0.75 rad/s (the noise-driven error at the noise edge included). `limit_cycle` draws the line
between them at `LIMIT_CYCLE_RMS`; a run is **unstable** when it diverged or cycles
(`unstable`), which is what sweeps call unstable and what the edge search finds by default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl.differentiator import ORDER

Array = NDArray[Any]  # float arrays: polynomials in z, highest power first


@dataclass(frozen=True)
class Loop:
    """The fast contour's polynomials in z (highest power first): c(z) = lhs + g·rhs, and the
    numerators of the noise transfers without their common factor g·(1 − a)^n·z^n."""

    lhs: Array
    rhs: Array
    pose: Array  # −(z − 1)·z^D·(z − b)/dt  (per unit of pose noise)
    wheel: Array  # −z^{D_c}·(z − b)          (per unit of velocity noise)
    gain: float  # (1 − a)^n
    n: int

    @classmethod
    def of(
        cls, dt: float, kind: str, tau: float, command: int = 0, pose: int = 0, lag: float = 0.0
    ) -> Loop:
        """dt [s]; differentiator kind and τ [s]; command and pose delay [ticks]; lag τ_a [s]."""
        n = ORDER[kind]
        a = float(np.exp(-dt / tau)) if n else 0.0
        b = float(np.exp(-dt / lag)) if lag > 0 else 0.0
        beta = lag / dt * (1.0 - b) if lag > 0 else 0.0
        delay = command + pose
        filt = np.asarray(np.poly(np.full(n, a))) if n else np.array([1.0])
        zb = np.array([1.0, -b]) if lag > 0 else np.array([1.0])
        lhs = np.polymul(np.polymul(np.polymul([1.0, -1.0], filt), _z(delay)), zb)
        rhs = np.r_[1.0, np.zeros(n)]
        if lag > 0:
            rhs = np.polymul(rhs, [1.0 - beta, beta - b])
        noise_pose = -np.polymul(np.polymul([1.0, -1.0], _z(delay)), zb) / dt
        noise_wheel = -np.polymul(_z(command), zb)
        return cls(lhs, rhs, noise_pose, noise_wheel, (1.0 - a) ** n, n)

    def characteristic(self, g: float) -> Array:
        return np.polyadd(self.lhs, g * self.gain * self.rhs)

    def stable(self, g: float) -> bool:
        return bool(np.all(np.abs(np.roots(self.characteristic(g))) < 1.0))

    def rms(self, g: float, numerator: Array, hold: int = 1) -> float:
        """RMS of e per unit std of a white input through ``numerator`` (`pose` or `wheel`);
        ``hold``: the input is held for that many ticks (a camera slower than the loop: the
        numerator gains a box of ``hold`` ticks, the variance is its phase average). inf where
        the loop is unstable."""
        den = self.characteristic(g)
        if np.abs(np.roots(den)).max(initial=0.0) >= 1.0:
            return math.inf
        num = g * self.gain * np.polymul(numerator, _z(self.n))
        if hold > 1:
            num = np.polymul(num, np.ones(hold))
            den = np.polymul(den, _z(hold - 1))
        return math.sqrt(_white_variance(num, den) / hold)


def _white_variance(num: Array, den: Array) -> float:
    """Σ h_k² of the impulse response of num(z)/den(z) (proper, stable): the variance of its
    output for a unit white input. In controllable canonical form x' = A x + B w,
    y = C x + d w, the variance is d² + C P Cᵀ with P = A P Aᵀ + B Bᵀ, summed by doubling
    (P ← P + AₖPAₖᵀ, Aₖ ← Aₖ²) until Aₖ vanishes."""
    num = np.r_[np.zeros(len(den) - len(num)), num] / den[0]
    den = den / den[0]
    m = len(den) - 1
    d = num[0]
    if m == 0:
        return float(d * d)
    C = num[1:] - d * den[1:]
    A = np.zeros((m, m))
    A[0] = -den[1:]
    A[np.arange(1, m), np.arange(m - 1)] = 1.0
    P = np.zeros((m, m))
    P[0, 0] = 1.0
    Ak = A
    for _ in range(64):
        P = P + Ak @ P @ Ak.T
        Ak = Ak @ Ak
        if not np.abs(Ak).max() > 1e-14:
            break
    return float(d * d + C @ P @ C)


#: Steady RMS of Θ_ω − m_ω [rad/s] above which a run that did not diverge is in a limit cycle:
#: in the gap between stable runs (≤ 0.75) and saturated cycles (≥ 2) on column3.
LIMIT_CYCLE_RMS = 1.0


def limit_cycle(residual_omega_rms: object) -> bool:
    """Whether a run with this steady |Θ_ω − m_ω| RMS [rad/s] (None or NaN: not measured, a
    diverged run) is in a limit cycle."""
    try:
        value = float(residual_omega_rms)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return math.isfinite(value) and value > LIMIT_CYCLE_RMS


def unstable(diverged: object, residual_omega_rms: object) -> bool:
    """Diverged (the detector fired) or in a limit cycle (`limit_cycle`)."""
    return bool(diverged) or limit_cycle(residual_omega_rms)


def _z(k: int) -> Array:
    """z^k as a polynomial."""
    return np.r_[1.0, np.zeros(k)]


def stability_bound(dt: float, kind: str, tau: float, delay: int = 0, lag: float = 0.0) -> float:
    """Smallest μ [s] for which the discrete fast contour is stable: every root of c(z) (module
    docstring) inside the unit circle, for dt [s], a differentiator ``kind`` with τ [s],
    ``delay`` ticks of latency (command + pose) and a motor lag ``lag`` [s]. The bound g* on
    g = dt/μ is found by bisection; μ_min = dt/g*. Without filter, delay or lag g* = 2
    (μ_min = dt/2)."""
    loop = Loop.of(dt, kind, tau, command=delay, lag=lag)
    lo, hi = 1e-6, 2.0
    if loop.stable(hi):
        hi = 4.0
        while loop.stable(hi) and hi < 1e6:
            hi *= 2
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if loop.stable(mid) else (lo, mid)
    return dt / lo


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


def noise_rms(mu: float, dt: float, loop: Loop, noise: Noise) -> tuple[float, float]:
    """Stationary RMS of Θ − m (v [m/s], ω [rad/s]) driven by the noise, for μ [s]."""
    g = dt / mu
    out = []
    for c in range(2):
        var = 0.0
        if noise.pose[c] > 0:
            var += (noise.pose[c] * loop.rms(g, loop.pose, noise.hold)) ** 2
        if noise.velocity[c] > 0:
            var += (noise.velocity[c] * loop.rms(g, loop.wheel)) ** 2
        out.append(math.sqrt(var) if math.isfinite(var) else math.inf)
    return out[0], out[1]


def noise_bound(mu_min: float, dt: float, loop: Loop, noise: Noise) -> float:
    """Smallest μ ≥ ``mu_min`` (the root-locus edge) at which peak |m| + √(2 ln N)·σ_e stays
    inside the Θ limit in both channels (bisection in log μ to 0.1 %). μ_min itself when there
    is no noise; inf when even μ = 10³ s leaves no room (|m| at the limit)."""
    if noise.quiet():
        return mu_min

    def inside(mu: float) -> bool:
        rms = noise_rms(mu, dt, loop, noise)
        return all(noise.m_max[c] + noise.extreme * rms[c] <= noise.limit[c] for c in range(2))

    lo = mu_min * 1.001  # at the root-locus edge itself the noise gain is unbounded
    if inside(lo):
        return lo
    hi = 2.0 * lo
    while not inside(hi):
        if hi > 1e3:
            return math.inf
        lo, hi = hi, 2.0 * hi
    while hi / lo > 1.001:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if inside(mid) else (mid, hi)
    return hi
