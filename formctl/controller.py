"""The control law of the paper: inverse dynamics (5)–(6) with the fast adaptive contour (12).

For robot i with measured pose x = [x, y, ψ] and reference x_r:

    F = ẋ_r + A (x_r − x)                      (3), with the reference velocity ẋ_r (feedforward)
    u = fᵀ(x) F + Θ                            (6), f(x) = [[cos ψ, 0], [sin ψ, 0], [0, 1]]
    Θ̇ = μ⁻¹ fᵀ(x) (F − ẋ̂)                      (12)

Choices formctl makes, where the paper leaves room:

* **Reference heading.** A unicycle cannot move sideways, so with ψ_r = path tangent a lateral
  offset is never corrected. With ``feedforward: true`` the heading reference is the direction of
  the desired planar velocity ṗ_r + A_xy (p_r − p): a robot left of its lane points back toward
  it, and the heading error is wrapped to (−π, π]. The feedforward heading rate is the lane's
  ψ̇_r = κ ṡ. With ``feedforward: false``, F = A(x_r − x) and ψ_r is the path tangent — the
  paper's literal law. Where the desired planar speed is below 1 mm/s its direction is
  meaningless and the path tangent is used.
* **Timing of (12).** The velocity ẋ̂ measured over the last tick was produced by the command
  sent one tick earlier, so it is compared with the F that command realised, not today's F.
* **Matched filtering.** ẋ̂ comes from a filtered differentiator (`formctl.differentiator`) of
  the measured poses, not from the simulator's state. The F side of (12) passes through the same
  filter, so both sides carry the same lag and the fast contour sees only m − Θ, filtered.
  Since fᵀf = I, fᵀ(F − ẋ) = fᵀF − fᵀẋ is evaluated in the robot frame: fᵀF is the commanded
  velocity without Θ and fᵀẋ̂ the measured forward speed and heading rate.
* **Saturation and anti-windup.** u is scaled at the wheel-speed limit keeping its curvature
  (`formctl.kinematics.saturate`). The F "realised" by a saturated command is the one with
  fᵀF = u_applied − Θ, so (12) keeps estimating m − Θ and Θ does not wind up while saturated.
* **Discrete stability.** Euler steps give Θ_{k+1} = Θ_k + (dt/μ)·H(z)(m − Θ_k) with H the filter;
  `stability_bound` computes the smallest stable μ for a dt and differentiator. A variant whose
  |Θ| passes ``theta_limit``, whose tracking error passes ``diverge_error`` or whose state is not
  finite is marked diverged at that tick and stops (zero command).

All arrays are batched: (B, N) per robot quantity, (B, N, 2) for u and Θ, (B, 3, 3) for A.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from formctl.differentiator import ORDER, FirstOrderCascade, body_velocity
from formctl.kinematics import wrap_angle
from formctl.planning import References

Array = NDArray[np.float64]


@dataclass
class ControllerParams:
    """Batched controller and robot parameters.

    A: (B, 3, 3) [1/s]; mu: (B,) [s]; adaptive, feedforward: (B,) bool; tau: (B,) [s];
    theta_limit: (B, 2) [m/s, rad/s]; diverge_error: (B,) [m];
    wheel_radius, axle, wheel_limit, steps_per_rev: (B, N) [m, m, steps/s, steps].
    """

    A: Array
    mu: Array
    adaptive: NDArray[np.bool_]
    feedforward: NDArray[np.bool_]
    order: int
    tau: Array
    theta_limit: Array
    diverge_error: Array
    wheel_radius: Array
    axle: Array
    wheel_limit: Array
    steps_per_rev: Array


@dataclass
class ControlOutput:
    """What one tick of the controller produced, for the recorder (all (B, N) or (B, N, 2)).

    u: applied command [m/s, rad/s]; theta: Θ used in u; F_psi: desired heading rate [rad/s];
    psi_rate: measured (filtered) heading rate [rad/s]; psi_ref: heading reference [rad];
    saturated: bool; diverged: (B,) bool, newly or previously diverged.
    """

    u: Array
    theta: Array
    F_psi: Array
    psi_rate: Array
    psi_ref: Array
    saturated: NDArray[np.bool_]
    diverged: NDArray[np.bool_]


class Controller:
    """The law (6) with the tuning law (12) for B groups of N robots.

    State: Θ (B, N, 2) [m/s, rad/s]; the previous measured pose; the filtered comparison of (12).
    The hot path works on (B, N) arrays per channel with few temporaries: one tick is a few
    dozen array operations whatever B and N are.
    """

    def __init__(self, p: ControllerParams, robots: int):
        self.p = p
        b = len(p.mu)
        shape = (b, robots)
        self.theta = np.zeros((b, robots, 2))
        self._th_v = self.theta[..., 0]
        self._th_w = self.theta[..., 1]
        self._filters = [FirstOrderCascade(p.order, p.tau) for _ in range(3)]  # d_v, d_ω, ψ̇
        self._prev: Array | None = None
        self._exp_v = np.zeros(shape)  # fᵀF realised by the last command, v channel
        self._exp_w = np.zeros(shape)
        self.psi_rate = np.zeros(shape)
        self.diverged = np.zeros(b, bool)
        self.diverged_at = np.full(b, np.nan)
        self._any_diverged = False
        diag = np.einsum("bii->bi", p.A)
        self._diagonal = bool(np.allclose(p.A, diag[:, :, None] * np.eye(3)))
        self._a = [np.ascontiguousarray(diag[:, i : i + 1]) for i in range(3)]  # (B, 1) each
        self._A = p.A[:, None]  # (B, 1, 3, 3)
        self._gain = (p.adaptive / p.mu)[:, None]  # μ⁻¹, or 0 for the baseline
        self._ff = p.feedforward.astype(float)[:, None]
        self._all_ff = bool(p.feedforward.all())
        self._inv_limit = (1.0 / p.theta_limit)[:, None, :]
        self._inv_err2 = (1.0 / p.diverge_error**2)[:, None]
        d = 2.0 * np.pi * p.wheel_radius / p.steps_per_rev  # metres per step
        self._half_axle = p.axle / 2.0
        self._limit_ms = p.wheel_limit * d  # wheel-speed limit [m/s]
        self._u = np.zeros((b, robots, 2))

    def step(self, poses: Array, ref: References, dt: float, t: float) -> ControlOutput:
        """One tick: measured poses (B, N, 3) [m, m, rad], references, tick length dt [s]."""
        x, y, psi = poses[..., 0], poses[..., 1], poses[..., 2]
        if self._prev is not None:
            w_v, w_w = body_velocity(self._prev, poses, dt)
            fd_v, fd_w, fpsi = self._filters
            d_v = fd_v.step(self._exp_v - w_v, dt)  # filtered fᵀ(F − ẋ̂), = m − Θ
            d_w = fd_w.step(self._exp_w - w_w, dt)
            self.psi_rate = fpsi.step(w_w, dt)
            g = self._gain * dt
            self._th_v += g * d_v
            self._th_w += g * d_w
        self._prev = poses.copy()

        ex = ref.x - x
        ey = ref.y - y
        ff = self._ff
        if self._diagonal:
            Fx = ref.vx * ff + self._a[0] * ex
            Fy = ref.vy * ff + self._a[1] * ey
        else:
            A = self._A
            Fx = ref.vx * ff + A[..., 0, 0] * ex + A[..., 0, 1] * ey
            Fy = ref.vy * ff + A[..., 1, 0] * ex + A[..., 1, 1] * ey
        steer = Fx * Fx + Fy * Fy > 1e-6
        if not self._all_ff:
            steer &= ff > 0
        psi_ref = np.where(steer, np.arctan2(Fy, Fx), ref.heading)
        epsi = wrap_angle(psi_ref - psi)
        if self._diagonal:
            Fpsi = ref.rate * ff + self._a[2] * epsi
        else:
            A = self._A
            Fx = Fx + A[..., 0, 2] * epsi
            Fy = Fy + A[..., 1, 2] * epsi
            Fpsi = ref.rate * ff + A[..., 2, 0] * ex + A[..., 2, 1] * ey + A[..., 2, 2] * epsi

        th_v, th_w = self._th_v, self._th_w
        v = np.cos(psi) * Fx + np.sin(psi) * Fy + th_v
        om = Fpsi + th_w
        # Curvature-preserving saturation: scale (v, ω) so the faster wheel is at its limit.
        peak = np.abs(v) + np.abs(om) * self._half_axle
        k = np.minimum(1.0, self._limit_ms / np.maximum(peak, 1e-12))
        u = self._u
        np.multiply(v, k, out=u[..., 0])
        np.multiply(om, k, out=u[..., 1])

        # Divergence: one cheap test per tick, the per-variant one only when it trips.
        worst = np.maximum((np.abs(self.theta) * self._inv_limit).max(axis=-1),
                           (ex * ex + ey * ey) * self._inv_err2)
        if not worst.max() < 1.0:  # also true for NaN, which propagates into worst
            self._mark_diverged(worst, t)
        if self._any_diverged:
            u[self.diverged] = 0.0
        np.subtract(u[..., 0], th_v, out=self._exp_v)
        np.subtract(u[..., 1], th_w, out=self._exp_w)
        return ControlOutput(u, self.theta, Fpsi, self.psi_rate, psi_ref, k < 1.0, self.diverged)

    def _mark_diverged(self, worst: Array, t: float) -> None:
        new = ~(worst < 1.0).all(axis=1) & ~self.diverged
        self.diverged |= new
        self.diverged_at[new] = t
        self._any_diverged = True


def stability_bound(dt: float, kind: str, tau: float, delay: int = 0) -> float:
    """Smallest μ [s] for which the discrete fast contour is stable.

    With Euler steps, a differentiator of ``ORDER[kind]`` first-order stages (pole a = e^{−dt/τ})
    and ``delay`` extra ticks of latency, Θ obeys
        (z − 1)·(z − a)^n·z^delay + g·(1 − a)^n·z^n = 0,   g = dt/μ,
    and is stable while every root lies inside the unit circle. The bound g* is found by bisection;
    μ_min = dt/g*. Without filter or delay g* = 2 (μ_min = dt/2).
    """
    n = ORDER[kind]
    a = float(np.exp(-dt / tau)) if n else 0.0

    def stable(g: float) -> bool:
        lhs = np.polymul(np.array([1.0, -1.0]), np.poly(np.full(n, a)) if n else np.array([1.0]))
        lhs = np.polymul(lhs, np.r_[1.0, np.zeros(delay)])
        rhs = g * (1 - a) ** n * np.r_[1.0, np.zeros(n)]
        poly = np.polyadd(lhs, rhs)
        return bool(np.all(np.abs(np.roots(poly)) < 1.0))

    lo, hi = 1e-6, 2.0
    if stable(hi):
        hi = 4.0
        while stable(hi) and hi < 1e6:
            hi *= 2
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return dt / lo
