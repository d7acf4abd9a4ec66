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
the recursion (14)–(19) itself, and docs/explanation/stability.md sets the edges against
measured ones (noise off: within 2 % on column3, 5 % on epuck3-real).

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

Modules: `loop` (`Loop`, `stability_bound`), `noise` (`noise_rms`, over many μ at once
`noise_rms_many`, `noise_bound`), `integral`
(the integral law's edge), `zplane` (polynomials in z on the unit circle).
"""

from formctl.stability.integral import (
    integral_bound,
    integral_characteristic,
    integral_critical,
)
from formctl.stability.loop import NOISE_MAX_DEGREE, Loop, stability_bound
from formctl.stability.noise import Loops, Noise, noise_bound, noise_rms, noise_rms_many

__all__ = [
    "NOISE_MAX_DEGREE",
    "Loop",
    "Loops",
    "Noise",
    "integral_bound",
    "integral_characteristic",
    "integral_critical",
    "noise_bound",
    "noise_rms",
    "noise_rms_many",
    "stability_bound",
]
