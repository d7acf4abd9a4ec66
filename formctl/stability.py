"""Where the discrete fast contour (12) stops working: its root locus, and its sensor noise.

**The recursion.** `formctl.kernels.control_variant` and `plant_tick`, one channel of one robot
linearised about a working point (m constant, the reference slow, the wheels inside their
limit); z is the shift by one tick of dt. x is the channel's true state at the start of a tick
(the heading ψ [rad]; for the forward channel the arc length along the path [m]), A_c its gain
in F (below (17)), u = fᵀF + Θ its command, D_c and D_p the command and pose delays [ticks],
D = D_c + D_p:

    (14)  V = z^{−D_c}·L(z)·u − m + w,   L(z) = N(z)/(z − b),   N(z) = (1 − β)z + β − b
          the velocity over a tick: the command of D_c ticks ago through the motor lag (pole
          b = e^{−dt/τ_a}; the tick's mean speed gives the zero, β = (τ_a/dt)(1 − b); L(1) = 1,
          and L = 1 without lag), less m, plus the wheels' noise w held for the tick;
    (15)  (z − 1)·x = dt·V                                       model (1) over the tick;
    (16)  x̂ = z^{−D_p}·x + ν                                    the camera: D_p ticks old, noise ν;
    (17)  fᵀF = −A_c·x̂ (+ the reference's terms, constant here)   the law (6), where
          forward A_c = A_xx (A_yy where the path runs along y: the larger of the two), and
          for the heading F_ψ = A_ψψ·(ψ_r − ψ̂) + ψ̇_r with the feed-forward ψ̇_r =
          (F_x Ḟ_y − F_y Ḟ_x)/|F|², Ḟ = ẍ_r + A(ẋ_r − f fᵀG) along the commanded motion:
          about straight motion at speed v, F = (v, 0), fᵀG = v and the commanded lateral
          speed v·sin ψ̂ give Ḟ_y = −A_yy·v·ψ̂, so ψ̇_r = −A_yy·ψ̂, a second feedback of the
          measured heading, and A_c = A_ψψ + A_yy (A_ψψ with ``controller.feedforward``
          off; ψ_r's own slow lateral term A_yy·e_y/v is left out);
    (18)  ŵ = (z − 1)/(z·dt)·x̂                  the measured rate: two measured poses' difference;
    (19)  (z − 1)·Θ = z·g·H(z)·(z^{−1}·fᵀF − ŵ),   H(z) = ((1 − a)z/(z − a))^n,   g = dt/μ
          the tuning law (12): the rate measured now against fᵀF of the last command
          (``expd`` = u_{k−1} − Θ_{k−1}), through the differentiator's n stages (pole
          a = e^{−dt/τ}), Euler's step of dt.

The rate measured at tick k was made by the command of tick k − 1 − D: with e = Θ − m and
Q = z^{−D}·L the error the filter sees is z^{−1}·[(1 − Q)·fᵀF − Q·e], and (1 − Q)·fᵀF is
fᵀ(F_{k−1} − F_{k−1−D}) (through the lag): the change of F over the delay, which the outer loop
(15)–(17) turns into feedback. Eliminating x and F (c = A_c·dt, the outer loop's gain a tick):

    (20)  fᵀF = −c·Q·e / (z − 1 + c·Q)
    (21)  c(z)·e = −g(1 − a)^n z^n (z − 1 + c)·[ (z − 1)(z − b)z^D/dt · ν + (z − b)z^{D_c} · w ]
    (22)  c(z) = (z − 1)(z − a)^n·K(z) + g(1 − a)^n z^n·N(z)·(z − 1 + c),
          K(z) = (z − 1)(z − b)z^D + c·N(z)

(without lag, b = β = 0: N(z) = z − b = z, and a common factor z drops out). K(z) = 0 are the
outer loop's own poles: it must be stable by itself (c below its own critical gain), else no μ
works. At c = 0 every term of (21)–(22) has the factor z − 1 and, divided by it,

    (23)  c₀(z) = (z − 1)(z − a)^n (z − b) z^D + g(1 − a)^n z^n N(z),

the contour without the coupling. The coupling raises the edge where there is delay (column3,
A_ψψ = 1.5: 6 %, 14 %, 29 % at 2, 5, 10 ticks; without delay or lag the crossing is at
z = −1, where c cancels; a motor lag alone moves it, 5 % at τ_a = 20 ms). With
``controller.predict`` (12) compares the rate with the command that made it: F leaves the
error, and the delays leave the loop (c = 0, D = 0; the lag's small share of F is left out).
`Loop` holds these polynomials, one per channel; tests/test_stability.py holds (22) against
the recursion (14)–(19) itself, and docs/explanation/stability.md sets the edges against measured
ones (noise
off: within 2 % on column3, 5 % on epuck3-real).

Two edges follow:

* **the root locus** (`stability_bound`): the smallest μ with every root of c(z) inside the
  unit circle in both channels; without filter, delay or lag μ_min = dt/2;
* **the noise** (`noise_bound`): near that edge the loop amplifies the noise without limit;
  formctl marks a variant diverged when |Θ| passes ``controller.theta_limit``, so the practical
  edge is the smallest μ at which the peak |m| plus the expected extreme of the noise-driven
  error, √(2 ln N)·σ_e over the N robot-ticks of a run (Gaussian extremes; an upper estimate,
  since neighbouring ticks are correlated), stays inside the limit in both channels. ν is
  white, std σ_xy [m] for the forward channel (the measured speed is the pose difference
  projected on the heading) and σ_ψ [rad] for the heading; w [m/s, rad/s] is the wheel noise
  and the rounding to whole steps (uniform, std q/√12).

**Integral action** (``controller.law: integral``, `formctl.controller`). The same channel,
(14)–(16), with the integrator in Θ's place: the kernel adds this tick's error before (6)
uses it, Θ_k = Θ_{k−1} + k_i·dt·e_k. Forward, e = −x̂ (the along-track error) and

    (24)  (z − 1)·Θ = −z·k_i·dt·x̂,   dt·u = −c·x̂ + dt·Θ,   c = A_xx·dt,

which with (14)–(16), m and the noise set aside ((z − 1)(z − b)z^D·x̂ = dt·N(z)·u), gives

    (25)  p(z) = (z − 1)·K(z) + κ·z·N(z),   κ = k_i·dt²,   K(z) as in (22).

The heading is not (25) with A_c = A_ψψ + A_yy: the integrator sees e = ψ_r − ψ̂, and the
steered reference ψ_r = −A_yy·ŷ/v moves with the lateral error ŷ, which integrates the heading
((z − 1)·y = v·dt·(z + 1)/2·ψ, the chord along the mean heading). The feed-forward's
ψ̇_r = −A_yy·ψ̂ stays outside the integral: ω = A_ψψ·e − A_yy·ψ̂ + Θ. With c_ψ = A_ψψ·dt,
c_y = A_yy·dt and H(z) = 2(z − 1) + c_y(z + 1), clearing 2(z − 1)²:

    (26)  p(z) = (z − 1)·[2(z − 1)²(z − b)z^D + 2c_y·N(z)(z − 1) + c_ψ·N(z)·H(z)]
                 + κ·z·H(z)·N(z),

which at c_y = 0 is 2(z − 1)·(25) with c = c_ψ. No differentiator enters either: the law uses no
measured rate, so the filter's τ leaves its edge (it shapes only the recorded ψ̇). At κ → 0
the integrator's root z = 1 moves to 1 − κ/c inside the circle, so the edge is the least
κ > 0 with a root on the circle: κ* = the least positive real value of −(z − 1)[…]/(z·H·N) on
z = e^{jω} (`integral_critical`), k_i* = κ*/dt², the smaller channel's (`integral_bound`).
Without delay or lag the roots cross at z = −1, k_i* ≈ 4/dt² (4·10⁴ s⁻² at 10 ms, far above
any useful gain). Delay brings the crossing to low frequency: for the forward channel the
continuous s² + A_xx·s + k_i with e^{−sDdt} crosses at k_i ≈ A_xx/(D·dt) (the phase
atan(A_xx/ω) of the proportional part, ω ≈ √k_i, used up by ω·D·dt): on column3
(A_xx = 0.5) 24.8, 9.9 and 4.9 s⁻² at 2, 5 and 10 ticks, below the heading's 73, 29 and 14;
tests/test_laws.py holds the forward edge against the simulated loop, and (26) against its
recursion. Without proportional gain (c = 0) no k_i > 0 is stable: an integrator on an
integrator.

`formctl.plant.mu_bound` applies both to a scenario, `formctl.plant.ki_bound` the integral
law's edge. What a finished run's Θ − m says about
the loop (diverged, limit cycle, noise-driven, stable) is `formctl.regime`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl.differentiator import ORDER

Array = NDArray[Any]  # float arrays: polynomials in z, highest power first


@dataclass(frozen=True)
class Loop:
    """One channel's fast contour as polynomials in z (highest power first): c(z) = lhs +
    g·gain·rhs (22) (or (23) without coupling), the numerators of the noise transfers (21)
    without their common factor g·(1 − a)^n·z^n; and the factors they are made of (filter pole
    a, stages n, lag pole b and β, delay ticks, the outer loop's gain c a tick)."""

    lhs: Array
    rhs: Array
    pose: Array  # −(z − 1)(z − 1 + c)(z − b)z^D/dt  (per unit of pose noise)
    wheel: Array  # −(z − 1 + c)(z − b)z^{D_c}       (per unit of velocity noise)
    gain: float  # (1 − a)^n
    n: int
    a: float = 0.0
    b: float = 0.0
    beta: float = 0.0
    lag: bool = False
    delay: int = 0
    outer: float = 0.0

    @classmethod
    def of(
        cls,
        dt: float,
        kind: str,
        tau: float,
        command: int = 0,
        pose: int = 0,
        lag: float = 0.0,
        outer: float = 0.0,
    ) -> Loop:
        """dt [s]; differentiator kind and τ [s]; command and pose delay [ticks]; lag τ_a [s];
        ``outer``: the channel's gain A_c in F [1/s] (0: the contour without the coupling)."""
        n = ORDER[kind]
        a = float(np.exp(-dt / tau)) if n else 0.0
        b = float(np.exp(-dt / lag)) if lag > 0 else 0.0
        beta = lag / dt * (1.0 - b) if lag > 0 else 0.0
        c = outer * dt
        delay = command + pose
        filt = np.asarray(np.poly(np.full(n, a))) if n else np.array([1.0])
        zb = np.array([1.0, -b]) if lag > 0 else np.array([1.0])
        zn = np.array([1.0 - beta, beta - b]) if lag > 0 else np.array([1.0])  # N(z), or z/z
        one = np.array([1.0, -1.0])
        shift = np.array([1.0])  # the factor z − 1 + c of (21)-(22); 1 when it cancels
        inner = np.polymul(_z(delay), zb)  # K(z)/(z − 1) at c = 0: (z − b)z^D
        if c > 0:
            shift = np.array([1.0, c - 1.0])
            inner = np.polyadd(np.polymul(one, inner), c * zn)  # K(z)
        lhs = np.polymul(np.polymul(one, filt), inner)
        rhs = np.polymul(np.polymul(_z(n), zn), shift)
        noise_pose = -np.polymul(np.polymul(np.polymul(one, shift), _z(delay)), zb) / dt
        noise_wheel = -np.polymul(np.polymul(shift, _z(command)), zb)
        gain = (1.0 - a) ** n
        return cls(lhs, rhs, noise_pose, noise_wheel, gain, n, a, b, beta, lag > 0, delay, c)

    @property
    def degree(self) -> int:
        return len(self.lhs) - 1

    def _crossing_gain(self, w: Array) -> Array:
        """G(ω) = −lhs/(gain·rhs) at z = e^{jω}, from the factors (no polynomial of degree D is
        evaluated): c(z) has a root e^{jω} exactly when g = G(ω)."""
        z = np.exp(1j * w)
        zd = np.exp(1j * w * self.delay)
        zb = z - self.b if self.lag else 1.0
        zn = (1.0 - self.beta) * z + self.beta - self.b if self.lag else 1.0
        inner = zd * zb  # K(z)/(z − 1 + c) at c = 0
        if self.outer > 0:
            inner = ((z - 1.0) * zd * zb + self.outer * zn) / (z - 1.0 + self.outer)
        num = -(z - 1.0) * (z - self.a) ** self.n * inner
        return np.asarray(num / (self.gain * z**self.n * zn))

    def _outer_gain(self, w: Array) -> Array:
        """The gain c at which the outer loop's K(z) has a root e^{jω}: −(z − 1)(z − b)z^D/N."""
        z = np.exp(1j * w)
        zb = z - self.b if self.lag else 1.0
        zn = (1.0 - self.beta) * z + self.beta - self.b if self.lag else 1.0
        return np.asarray(-(z - 1.0) * zb * np.exp(1j * w * self.delay) / zn)

    def critical_gain(self) -> float:
        """The smallest g > 0 at which a root of c(z) reaches the unit circle (every root is
        inside for 0 < g < g*): the least positive real value of G(ω) over ω in (0, π]
        (`_least_real`); inf if there is none; 0 when the outer loop alone is unstable."""
        if self.outer > 0 and self.outer >= _least_real(self._outer_gain, self.delay + 2):
            return 0.0
        return _least_real(self._crossing_gain, self.delay + self.n + 3)

    def critical_frequency(self) -> float:
        """ω* [rad/tick] where the roots cross the circle at g*: a limit cycle's frequency."""
        return _least_real(self._crossing_gain, self.delay + self.n + 3, at=True)

    def characteristic(self, g: float) -> Array:
        return np.polyadd(self.lhs, g * self.gain * self.rhs)

    def stable(self, g: float) -> bool:
        return bool(np.all(np.abs(np.roots(self.characteristic(g))) < 1.0))

    def rms(self, g: float, numerator: Array, hold: int = 1) -> float:
        """RMS of e per unit std of a white input through ``numerator`` (`pose` or `wheel`);
        ``hold``: the input is held for that many ticks (a camera slower than the loop: the
        numerator gains a box of ``hold`` ticks, the variance is its phase average). inf where
        the loop is unstable. Loops beyond `NOISE_MAX_DEGREE` integrate |H(e^{jω})|² over a
        grid instead of the Lyapunov sum (the same number, to the grid's resolution of the
        resonance; milliseconds where the sum would take minutes)."""
        if self.degree > NOISE_MAX_DEGREE:
            return self._spectral_rms(g, numerator, hold)
        den = self.characteristic(g)
        if np.abs(np.roots(den)).max(initial=0.0) >= 1.0:
            return math.inf
        num = g * self.gain * np.polymul(numerator, _z(self.n))
        if hold > 1:
            num = np.polymul(num, np.ones(hold))
            den = np.polymul(den, _z(hold - 1))
        return math.sqrt(_white_variance(num, den) / hold)

    def _spectral_rms(self, g: float, numerator: Array, hold: int) -> float:
        """`rms` as (1/π)∫₀^π |H(e^{jω})|² dω by the midpoint rule, 32 points per tick of the
        loop's degree (at least 2¹⁵); inf at or past the critical gain."""
        if g >= self.critical_gain():
            return math.inf
        k = max(1 << 15, 32 * self.degree)
        z = np.exp(1j * (np.arange(k) + 0.5) * math.pi / k)
        h = (
            g
            * self.gain
            * z**self.n
            * np.polyval(numerator, z)
            / np.polyval(self.characteristic(g), z)
        )
        if hold > 1:
            h = h * np.polyval(np.ones(hold), z)
        return math.sqrt(float(np.mean(np.abs(h) ** 2)) / hold)


def _least_real(G: Callable[[Array], Array], phase: int, at: bool = False) -> float:
    """The least positive real value of G(ω) over ω in (0, π] (or, with ``at``, the ω where it
    is taken): where Im G changes sign on a grid fine for ``phase`` radians of phase a radian
    (16 points per radian of it, at least 2¹⁴), refined by bisection; inf (π) if none."""
    grid = max(1 << 14, 16 * phase)
    w = np.linspace(0.0, np.pi, grid + 1)[1:]
    g_w = G(w)
    im = g_w.imag
    cut = np.nonzero(np.signbit(im[:-1]) != np.signbit(im[1:]))[0]
    re = g_w.real
    guess = re[cut] - im[cut] * (re[cut + 1] - re[cut]) / (im[cut + 1] - im[cut])
    candidates = cut[guess > 0][np.argsort(guess[guess > 0])][:4]
    best, where = (float(re[-1]), math.pi) if re[-1] > 0 else (math.inf, math.pi)  # ω = π: real
    for i in candidates:
        lo, hi = float(w[i]), float(w[i + 1])
        neg = bool(np.signbit(im[i]))
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if bool(np.signbit(G(np.array([mid]))[0].imag)) == neg:
                lo = mid
            else:
                hi = mid
        g = G(np.array([0.5 * (lo + hi)]))[0]
        if 0 < g.real < best:
            best, where = float(g.real), 0.5 * (lo + hi)
    return where if at else best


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


def _z(k: int) -> Array:
    """z^k as a polynomial."""
    return np.r_[1.0, np.zeros(k)]


def stability_bound(
    dt: float,
    kind: str,
    tau: float,
    delay: int = 0,
    lag: float = 0.0,
    outer: tuple[float, ...] = (0.0,),
) -> float:
    """Smallest μ [s] for which the discrete fast contour is stable: every root of c(z) (22)
    inside the unit circle, for dt [s], a differentiator ``kind`` with τ [s], ``delay`` ticks
    of latency (command + pose), a motor lag ``lag`` [s] and each channel's gain A_c in F
    [1/s] (``outer``; (0,): the contour without the coupling (23)): μ_min = dt/g*, g* the
    least critical gain over the channels (`Loop.critical_gain`, where c(z) first has a root
    on the circle: milliseconds even for thousands of ticks of delay); inf when an outer loop
    is unstable by itself. Without filter, delay or lag g* = 2 (μ_min = dt/2)."""
    g = min(Loop.of(dt, kind, tau, command=delay, lag=lag, outer=c).critical_gain() for c in outer)
    return dt / g if g > 0 else math.inf


#: Loops of higher degree (delay ticks + stages + 3) keep the root-locus edge: their noise gain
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


Loops = tuple[Loop, Loop]  # the forward and the heading channel's


def noise_rms(mu: float, dt: float, loops: Loops, noise: Noise) -> tuple[float, float]:
    """Stationary RMS of Θ − m (v [m/s], ω [rad/s]) driven by the noise, for μ [s]; ``loops``:
    each channel's (`Loop.of` with its gain in F); 0 without noise, inf where unstable."""
    g = dt / mu
    out = []
    for c in range(2):
        var = 0.0
        if noise.pose[c] > 0:
            var += (noise.pose[c] * loops[c].rms(g, loops[c].pose, noise.hold)) ** 2
        if noise.velocity[c] > 0:
            var += (noise.velocity[c] * loops[c].rms(g, loops[c].wheel)) ** 2
        out.append(math.sqrt(var) if math.isfinite(var) else math.inf)
    return out[0], out[1]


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


def integral_critical(
    dt: float,
    command: int = 0,
    pose: int = 0,
    lag: float = 0.0,
    outer: float = 0.0,
    lateral: float = 0.0,
) -> float:
    """κ* = k_i*·dt² of one channel (26): the least κ > 0 at which p(z) has a root on the unit
    circle; ``outer`` its proportional gain A_c [1/s] (for the heading A_ψψ alone), ``lateral``
    the steering gain A_yy [1/s] of the heading channel (0: the forward channel, (25)); 0 when
    the channel has no proportional gain or its loop is unstable without the integral."""
    if outer <= 0:
        return 0.0
    loop = Loop.of(dt, "difference", 1.0, command=command, pose=pose, lag=lag, outer=outer)
    cy = lateral * dt
    if _least_real(lambda w: _integral_parts(loop, cy, w)[2], loop.delay + 4) <= 1.0:
        return 0.0  # the proportional loop alone (26 at κ = 0, its factor z − 1 aside) is unstable

    def crossing(w: Array) -> Array:
        inner, hzn, _ = _integral_parts(loop, cy, w)
        return np.asarray(-(np.exp(1j * w) - 1.0) * inner / hzn)

    return _least_real(crossing, loop.delay + 4)


def _integral_parts(loop: Loop, cy: float, w: Array) -> tuple[Array, Array, Array]:
    """At z = e^{jω}: the bracket of (26), z·H(z)·N(z), and the gain s at which the bracket
    with c_ψ·s in place of c_ψ has a root there (its own loop's critical multiple)."""
    z = np.exp(1j * w)
    zb = z - loop.b if loop.lag else z
    zn = (1.0 - loop.beta) * z + loop.beta - loop.b if loop.lag else z
    h = 2.0 * (z - 1.0) + cy * (z + 1.0)
    plant = 2.0 * (z - 1.0) ** 2 * zb * np.exp(1j * w * loop.delay) + 2.0 * cy * zn * (z - 1.0)
    inner = plant + loop.outer * zn * h
    return inner, z * h * zn, -plant / (loop.outer * zn * h)


def integral_characteristic(
    dt: float,
    ki: float,
    command: int = 0,
    pose: int = 0,
    lag: float = 0.0,
    outer: float = 0.0,
    lateral: float = 0.0,
) -> Array:
    """p(z) (26) as a polynomial (highest power first), to check its roots directly."""
    loop = Loop.of(dt, "difference", 1.0, command=command, pose=pose, lag=lag, outer=outer)
    b, beta, cy = loop.b, loop.beta, lateral * dt
    zb = np.array([1.0, -b]) if lag > 0 else np.array([1.0, 0.0])
    zn = np.array([1.0 - beta, beta - b]) if lag > 0 else np.array([1.0, 0.0])
    one = np.array([1.0, -1.0])
    if cy == 0:  # (25): (26) without steering is 2(z − 1)·(25)
        k = np.polyadd(np.polymul(np.polymul(one, zb), _z(loop.delay)), loop.outer * zn)
        return np.polyadd(np.polymul(one, k), ki * dt * dt * np.polymul(_z(1), zn))
    h = np.polyadd(2.0 * one, cy * np.array([1.0, 1.0]))
    moved = np.polymul(np.polymul(2.0 * np.polymul(one, one), zb), _z(loop.delay))
    plant = np.polyadd(moved, 2.0 * cy * np.polymul(zn, one))
    inner = np.polyadd(plant, loop.outer * np.polymul(zn, h))
    return np.polyadd(np.polymul(one, inner), ki * dt * dt * np.polymul(_z(1), np.polymul(h, zn)))


def integral_bound(
    dt: float,
    delay: int = 0,
    lag: float = 0.0,
    forward: float = 0.0,
    heading: float = 0.0,
    lateral: float = 0.0,
) -> float:
    """Largest k_i [1/s²] below which the integral law's loop (26) is stable in both channels,
    for dt [s], ``delay`` ticks (command + pose), a motor lag [s], the forward channel's gain
    A_xx and the heading's A_ψψ [1/s], and the steering gain A_yy [1/s] (0 with
    ``controller.feedforward`` off, whose heading reference is the path's tangent); 0 when a
    channel has no proportional gain."""
    v = integral_critical(dt, delay, 0, lag, forward)
    w = integral_critical(dt, delay, 0, lag, heading, lateral)
    return min(v, w) / (dt * dt)
