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
    numerators of the noise transfers without their common factor g·(1 − a)^n·z^n; and the
    factors they are made of (filter pole a, stages n, lag pole b and β, delay ticks)."""

    lhs: Array
    rhs: Array
    pose: Array  # −(z − 1)·z^D·(z − b)/dt  (per unit of pose noise)
    wheel: Array  # −z^{D_c}·(z − b)          (per unit of velocity noise)
    gain: float  # (1 − a)^n
    n: int
    a: float = 0.0
    b: float = 0.0
    beta: float = 0.0
    lag: bool = False
    delay: int = 0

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
        gain = (1.0 - a) ** n
        return cls(lhs, rhs, noise_pose, noise_wheel, gain, n, a, b, beta, lag > 0, delay)

    @property
    def degree(self) -> int:
        return len(self.lhs) - 1

    def _crossing_gain(self, w: Array) -> Array:
        """G(ω) = −lhs/(gain·rhs) at z = e^{jω}, from the factors (no polynomial of degree D is
        evaluated): c(z) has a root e^{jω} exactly when g = G(ω)."""
        z = np.exp(1j * w)
        num = -(z - 1.0) * (z - self.a) ** self.n * np.exp(1j * w * self.delay)
        den = self.gain * z**self.n
        if self.lag:
            num = num * (z - self.b)
            den = den * ((1.0 - self.beta) * z + self.beta - self.b)
        return np.asarray(num / den)

    def critical_gain(self) -> float:
        """The smallest g > 0 at which a root of c(z) reaches the unit circle (every root is
        inside for 0 < g < g*): the least positive real value of G(ω) over ω in (0, π], found
        where Im G changes sign on a grid fine for the delay's phase (16 points per radian of
        it, at least 2¹⁴) and refined by bisection; inf if there is none."""
        grid = max(1 << 14, 16 * (self.delay + self.n + 2))
        w = np.linspace(0.0, np.pi, grid + 1)[1:]
        G = self._crossing_gain(w)
        im = G.imag
        cut = np.nonzero(np.signbit(im[:-1]) != np.signbit(im[1:]))[0]
        guess = G.real[cut] - im[cut] * (G.real[cut + 1] - G.real[cut]) / (im[cut + 1] - im[cut])
        candidates = cut[guess > 0][np.argsort(guess[guess > 0])][:4]
        best = float(G.real[-1]) if G.real[-1] > 0 else math.inf  # ω = π: G is real there
        for i in candidates:
            lo, hi = float(w[i]), float(w[i + 1])
            neg = bool(np.signbit(im[i]))
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if bool(np.signbit(self._crossing_gain(np.array([mid]))[0].imag)) == neg:
                    lo = mid
                else:
                    hi = mid
            g = self._crossing_gain(np.array([0.5 * (lo + hi)]))[0]
            if g.real > 0:
                best = min(best, float(g.real))
        return best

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
    ``delay`` ticks of latency (command + pose) and a motor lag ``lag`` [s]: μ_min = dt/g*, g*
    the loop's critical gain (`Loop.critical_gain`, where c(z) first has a root on the circle:
    milliseconds even for thousands of ticks of delay). Without filter, delay or lag g* = 2
    (μ_min = dt/2)."""
    return dt / Loop.of(dt, kind, tau, command=delay, lag=lag).critical_gain()


#: Loops of higher degree (delay ticks + stages + 2) keep the root-locus edge: their noise gain
#: (a Lyapunov sum of that order) would take seconds, and with that much delay the root locus
#: dominates (column3: the noise moves the edge by 0.9 % at 2 ticks, 0.2 % at 5, none at 10).
NOISE_MAX_DEGREE = 64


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
    is no noise or it does not bind 0.1 % above μ_min; inf when even μ = 10³ s leaves no room
    (|m| at the limit)."""
    if noise.quiet() or loop.degree > NOISE_MAX_DEGREE:
        return mu_min

    def inside(mu: float) -> bool:
        rms = noise_rms(mu, dt, loop, noise)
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
