"""One channel's discrete fast contour (`Loop`: c(z) (22), the noise transfers (21)) and the
root-locus edge μ_min (`stability_bound`); the equations are in `formctl.stability`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formctl.differentiator import ORDER
from formctl.stability.zplane import Array, largest_roots, least_real, white_variances, z_power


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
        inner = np.polymul(z_power(delay), zb)  # K(z)/(z − 1) at c = 0: (z − b)z^D
        if c > 0:
            shift = np.array([1.0, c - 1.0])
            inner = np.polyadd(np.polymul(one, inner), c * zn)  # K(z)
        lhs = np.polymul(np.polymul(one, filt), inner)
        rhs = np.polymul(np.polymul(z_power(n), zn), shift)
        noise_pose = -np.polymul(np.polymul(np.polymul(one, shift), z_power(delay)), zb) / dt
        noise_wheel = -np.polymul(np.polymul(shift, z_power(command)), zb)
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
        (`least_real`); inf if there is none; 0 when the outer loop alone is unstable."""
        if self.outer > 0 and self.outer >= least_real(self._outer_gain, self.delay + 2):
            return 0.0
        return least_real(self._crossing_gain, self.delay + self.n + 3)

    def critical_frequency(self) -> float:
        """ω* [rad/tick] where the roots cross the circle at g*: a limit cycle's frequency."""
        return least_real(self._crossing_gain, self.delay + self.n + 3, at=True)

    def characteristic(self, g: float) -> Array:
        return np.polyadd(self.lhs, g * self.gain * self.rhs)

    def characteristics(self, g: Array) -> Array:
        """c(z) at each gain of ``g`` (B,) → (B, degree + 1): the rows `characteristic` gives."""
        width = max(len(self.lhs), len(self.rhs))
        out = np.zeros((len(g), width))
        out[:, width - len(self.rhs) :] = (g * self.gain)[:, None] * self.rhs
        out[:, width - len(self.lhs) :] += self.lhs
        return out

    def stable(self, g: float) -> bool:
        return bool(np.all(np.abs(np.roots(self.characteristic(g))) < 1.0))

    def rms(self, g: float, numerator: Array, hold: int = 1) -> float:
        """RMS of e per unit std of a white input through ``numerator`` (`pose` or `wheel`);
        ``hold``: the input is held for that many ticks (a camera slower than the loop: the
        numerator gains a box of ``hold`` ticks, the variance is its phase average). inf where
        the loop is unstable. Loops beyond `NOISE_MAX_DEGREE` integrate |H(e^{jω})|² over a
        grid instead of the Lyapunov sum (the same number, to the grid's resolution of the
        resonance; milliseconds where the sum would take minutes)."""
        return float(self.rms_many(np.array([g], dtype=float), numerator, hold)[0])

    def rms_many(self, g: Array, numerator: Array, hold: int = 1) -> Array:
        """`rms` at each gain of ``g`` (B,) → (B,), the Lyapunov sums of the stable ones
        together (`white_variances`): each the number `rms` gives for its gain alone."""
        out = np.full(len(g), math.inf)
        if self.degree > NOISE_MAX_DEGREE:
            for i, gi in enumerate(g.tolist()):
                out[i] = self._spectral_rms(gi, numerator, hold)
            return out
        den = self.characteristics(g)
        ok = np.flatnonzero(largest_roots(den) < 1.0)
        if not ok.size:
            return out
        num = (g[ok] * self.gain)[:, None] * np.polymul(numerator, z_power(self.n))
        den = den[ok]
        if hold > 1:
            pairs = [
                (np.polymul(n, np.ones(hold)), np.polymul(d, z_power(hold - 1)))
                for n, d in zip(num, den, strict=True)
            ]
            if len({(len(n), len(d)) for n, d in pairs}) > 1:  # a leading zero trimmed
                var = np.array([white_variances(n[None], d[None])[0] for n, d in pairs])
            else:
                var = white_variances(
                    np.array([n for n, _ in pairs]), np.array([d for _, d in pairs])
                )
        else:
            var = white_variances(num, den)
        out[ok] = np.sqrt(var / hold)
        return out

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


#: Loops of higher degree (delay ticks + stages + 3) keep the root-locus edge: their noise gain
#: (a Lyapunov sum of that order) would take seconds, and with that much delay the root locus
#: dominates (column3: the noise moves the edge by 0.9 % at 2 ticks, 0.2 % at 5, none at 10).
NOISE_MAX_DEGREE = 64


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
