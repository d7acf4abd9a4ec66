"""The control law of the paper: inverse dynamics (5)–(6) with the fast adaptive contour (12).

For robot i with measured pose x = [x, y, ψ] and reference x_r:

    F = ẋ_r + A (x_r − x)                      (3), with the reference velocity ẋ_r (feedforward)
    u = fᵀ(x) F + Θ                            (6), f(x) = [[cos ψ, 0], [sin ψ, 0], [0, 1]]
    Θ̇ = μ⁻¹ fᵀ(x) (F − ẋ̂)                      (12)

Choices formctl makes, where the paper leaves room:

* **Reference heading.** A unicycle cannot move sideways, so with ψ_r = path tangent a lateral
  offset is never corrected. With ``feedforward: true`` the heading reference is the direction of
  the desired planar velocity ṗ_r + A_xy (p_r − p): a robot left of its lane points back toward
  it, and the heading error is wrapped to (−π, π]. The feedforward heading rate is the
  derivative of that reference, ψ̇_r = (F_x Ḟ_y − F_y Ḟ_x)/|F|² with Ḟ = ẍ_r + A_xy(ṗ_r − ṗ),
  the lane's acceleration ẍ_r = κṡ·(−ẏ_r, ẋ_r) and the motion the law commands, ṗ = f fᵀF
  (model (1) with Θ = m), so no measured rate is differentiated. On the lane (p = p_r, ψ = ψ_r)
  it is the lane's κṡ; off it, it also turns the robot as its correction direction turns. Against
  κṡ alone it lowers the RMS path deviation by 13–17 % in both variants on column3, polyline3,
  wedge5-spline, epuck3 and epuck3-real, and the baseline's by 12 % on cargo3, where the adaptive
  one, with a towed box in MuJoCo, rises from 0.12 to 0.14 mm (``formctl run`` on each bundled
  scenario, default seed). With ``feedforward: false``,
  F = A(x_r − x) and ψ_r is the path tangent — the paper's literal law. Where the desired planar
  speed is below 1 mm/s its direction is meaningless and the path tangent is used.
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
  The same holds for whatever the backend actually applied (`Controller.applied`: a real robot
  held at zero, rate-limited, rounded to whole steps). While a pose is stale, (12) pauses.
* **Discrete stability.** Euler steps give Θ_{k+1} = Θ_k + (dt/μ)·H(z)(m − Θ_k) with H the filter;
  `formctl.stability.stability_bound` computes the smallest stable μ for a dt, differentiator,
  delay (command + pose, in ticks) and motor lag, and `formctl.stability.noise_bound` the
  larger one the sensor noise sets. A variant whose
  |Θ| passes ``theta_limit``, whose tracking error passes ``diverge_error`` or whose state is not
  finite is marked diverged at that tick and stops (zero command).

* **Latency compensation** (``predict``, beyond the paper). With D = command + pose delay ticks,
  the velocity measured at tick k was produced by the command sent at k − 1 − D, so the error (12)
  sees is m − Θ_{k−1−D}: the delay sits inside the fast contour and shrinks its stable range
  (`formctl.stability.stability_bound`). A Smith predictor takes it out: (12) compares the
  measured velocity with that old command less the *current* Θ, u_{k−1−D} − Θ_k − ẋ̂ = m − Θ_k on
  the model, so the contour is the undelayed one; and the law (6) acts on the measured pose
  carried forward by model (1) over the D commands already sent (m estimated by Θ), the state at
  which the new command will arrive, command_delay after now; so the law's reference is the one
  of that time too, carried ahead along its own velocity (x_r + τ·ẋ_r, ψ_r + τ·ψ̇_r with τ the
  command delay; on column3's sinusoid the tangent errs by κv²τ²/2 < 0.05 mm at 0.1 s). Without
  that the group lagged its references by command_delay × speed (6.0 mm at 0.1 s and 0.06 m/s;
  0.19 mm with it, tests/test_plant.py). The metrics still judge the true pose against the
  reference of now.

* **The law** (``controller.law``, beyond the paper: the alternatives it is compared with).
  ``adaptive`` is the law above. ``none`` drops Θ (the baseline, u = fᵀF; ``adaptive: false``
  names it too). ``integral`` replaces (12) by integral action on the feedback part of F, per
  body channel: Θ_I = k_i ∫ fᵀ(x)(x_r − x) dt, the along-track error [m] for v and the heading
  error ψ_r − ψ [rad] for ω, so u = fᵀF + Θ_I with k_i [1/s²]. Per body channel, because m
  enters (1) there: its steady state Θ_I = m is a constant for a constant m whatever the path's
  heading, where an integrator of the world-frame errors x, y would have to follow m_v turning
  with the robot. Θ_I takes Θ's place in (6), so the metrics of Θ − m and the divergence
  detector judge it alike. Anti-windup: a robot whose last command was saturated, or stopped
  by the backend, does not integrate over the tick (conditional integration: while the
  wheels saturate Θ_I holds). It uses no differentiator, so τ does not enter its loop;
  `formctl.stability.integral_bound` gives its edge in k_i. ``docs/explanation/laws.md`` compares
  the
  three and derives Θ as a disturbance observer.

All arrays are batched: (B, N) per robot quantity, (B, N, 2) for u and Θ, (B, 3, 3) for A.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl import kernels
from formctl.differentiator import stage_gain
from formctl.planning import References

#: ``controller.law`` by its code in the kernels (`formctl.kernels.LAW_NONE` …).
LAWS = ("none", "adaptive", "integral")

Array = NDArray[Any]  # float arrays; shapes are in the docstrings


@dataclass
class ControllerParams:
    """Batched controller and robot parameters.

    A: (B, 3, 3) [1/s]; mu: (B,) [s]; adaptive, feedforward: (B,) bool; tau: (B,) [s];
    theta_limit: (B, 2) [m/s, rad/s]; diverge_error: (B,) [m];
    wheel_radius, axle, wheel_limit, steps_per_rev: (B, N) [m, m, steps/s, steps];
    predict: (B,) bool latency compensation over lead (B,) known delay ticks (command + pose),
    the reference carried ahead over ahead (B,) ticks (the command delay's); law (B,) the
    law's code (`LAWS`; default: adaptive where ``adaptive``, else none), ki (B,) [1/s²] the
    integral gain of law integral.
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
    predict: NDArray[np.bool_] | None = None
    lead: NDArray[np.intp] | None = None
    ahead: NDArray[np.intp] | None = None
    law: NDArray[np.intp] | None = None
    ki: Array | None = None


@dataclass
class ControlOutput:
    """What one tick of the controller produced, for the recorder (all (B, N) or (B, N, 2)).

    u: applied command [m/s, rad/s]; theta: Θ used in u; F_psi: desired heading rate [rad/s];
    psi_rate: measured (filtered) heading rate [rad/s]; psi_ref: heading reference [rad];
    diverged: (B,) bool, newly or previously diverged. The arrays are the controller's own,
    overwritten by the next tick: copy what must be kept.
    """

    u: Array
    theta: Array
    F_psi: Array
    psi_rate: Array
    psi_ref: Array
    diverged: NDArray[np.bool_]


class Controller:
    """The law (6) with the tuning law (12) for B groups of N robots.

    State: Θ (B, N, 2) [m/s, rad/s]; the previous measured pose; the filter stages of (12).
    The per-robot equations are in `formctl.kernels.control_tick`, which the fused simulator
    loop calls too.
    """

    def __init__(self, p: ControllerParams, robots: int):
        self.p = p
        b = len(p.mu)
        shape = (b, robots)
        self.theta = np.zeros((b, robots, 2))
        self.prev = np.zeros((b, robots, 3))
        self.prev_ok = np.zeros(shape, bool)  # no previous pose yet
        self.fresh = np.ones(shape, bool)
        self.stages = np.zeros((3, max(p.order, 1), b, robots))
        self.expected = np.zeros((b, robots, 2))  # fᵀF realised by the last command
        self.psi_rate = np.zeros(shape)
        self.diverged = np.zeros(b, bool)
        self.diverged_at = np.full(b, np.nan)
        law = (
            np.where(p.adaptive, kernels.LAW_ADAPTIVE, kernels.LAW_NONE) if p.law is None else p.law
        )
        self.law = np.ascontiguousarray(law, np.intp)
        self.integral = bool(np.any(self.law == kernels.LAW_INTEGRAL))
        # μ⁻¹ for Θ (12), 0 for the baseline and the integral law
        self.gain = np.where(self.law == kernels.LAW_ADAPTIVE, 1.0 / p.mu, 0.0)
        self.ki = np.zeros(b) if p.ki is None else np.ascontiguousarray(p.ki, float)
        self.held = np.zeros(shape)
        self.ff = p.feedforward.astype(float)
        self.theta_limit = np.ascontiguousarray(p.theta_limit, dtype=float)
        self.err2 = np.asarray(p.diverge_error, float) ** 2
        self.half_axle = np.ascontiguousarray(p.axle / 2.0)
        # Wheel-speed limit as a body speed [m/s]: limit [steps/s] × metres per step.
        self.limit_ms = np.ascontiguousarray(
            p.wheel_limit * 2.0 * np.pi * p.wheel_radius / p.steps_per_rev
        )
        self.A = np.ascontiguousarray(p.A, dtype=float)
        self._tau = np.asarray(p.tau, float)
        self._dt = -1.0
        self.alpha = np.zeros(b)
        self.u = np.zeros((b, robots, 2))
        self.F_psi = np.zeros(shape)
        self.psi_ref = np.zeros(shape)
        self.predict = np.zeros(b) if p.predict is None else np.asarray(p.predict, float).reshape(b)
        self.lead = np.zeros(b, np.intp) if p.lead is None else np.asarray(p.lead, np.intp)
        self.ahead = np.zeros(b, np.intp) if p.ahead is None else np.asarray(p.ahead, np.intp)
        self.hist = np.zeros((int(self.lead.max(initial=0)) + 2, b, robots, 2))
        self.tick = np.zeros(1, np.int64)

    def filter_gain(self, dt: float) -> Array:
        """Stage gain α = 1 − e^{−dt/τ} (B,) of the differentiator filters for a tick of dt [s]."""
        if dt != self._dt:  # real-time ticks vary; simulated ones don't
            self._dt = dt
            self.alpha = stage_gain(dt, self._tau)
        return self.alpha

    def gains(self, dt: float) -> kernels.Gains:
        """The parameters as `kernels.control_tick` takes them, for a tick of dt [s]."""
        return kernels.Gains(
            self.A,
            self.gain,
            self.ff,
            self.p.order,
            self.filter_gain(dt),
            self.theta_limit,
            self.err2,
            self.half_axle,
            self.limit_ms,
            self.predict,
            self.lead,
            self.ahead,
            self.law,
            self.ki,
        )

    def state(self) -> kernels.ControlState:
        """The state arrays, updated in place by the kernels."""
        return kernels.ControlState(
            self.theta,
            self.prev,
            self.prev_ok,
            self.stages,
            self.expected,
            self.psi_rate,
            self.diverged,
            self.diverged_at,
            self.u,
            self.F_psi,
            self.psi_ref,
            self.fresh,
            self.hist,
            self.tick,
            self.held,
        )

    def step(
        self, poses: Array, ref: References, dt: float, t: float, fresh: Array | None = None
    ) -> ControlOutput:
        """One tick: measured poses (B, N, 3) [m, m, rad], references, tick length dt [s];
        fresh (B, N): which poses are fresh (default all)."""
        poses = np.ascontiguousarray(poses, dtype=float)
        self.fresh[...] = True if fresh is None else fresh
        kernels.control_tick(poses, ref.data, float(dt), float(t), self.gains(dt), self.state())
        return ControlOutput(
            self.u, self.theta, self.F_psi, self.psi_rate, self.psi_ref, self.diverged
        )

    def applied(self, u: Array) -> None:
        """The backend applied u (B, N, 2) instead of the command computed (a robot stopped,
        rate-limited, rounded to whole steps): (12) compares the measured motion with the F that
        u realises, u − Θ, so Θ does not wind up while the robots are held. The integral law
        does not integrate over the next tick where a robot was stopped (u = 0 against a
        command that was not); rate limits and rounding, small against the command, do not
        stop it."""
        np.subtract(u, self.theta, out=self.expected)
        if self.integral:  # ``held`` is read by the integral law only
            v, w, c = u[..., 0], u[..., 1], self.u
            stopped = (v == 0.0) & (w == 0.0) & ((c[..., 0] != 0.0) | (c[..., 1] != 0.0))
            self.held[stopped] = 1.0
        self.hist[(self.tick[0] - 1) % len(self.hist)] = u
