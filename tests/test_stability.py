"""formctl.stability: the noise theory of the fast contour against closed forms, a Monte Carlo
of the recursion it models, and the simulator; the root locus with the outer loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formctl.loop.runner import simulate
from formctl.plant import loops_of, mu_bound, noise_of
from formctl.scenario import load_scenario
from formctl.stability import (
    Loop,
    Noise,
    noise_bound,
    noise_rms,
    stability_bound,
)
from formctl.stability.noise import noise_rms_many
from formctl.stability.zplane import largest_roots, white_variance, white_variances

DT, TAU = 0.01, 0.03


def test_the_variance_of_an_ar1_process_is_one_over_one_minus_a_squared():
    for a in (0.0, 0.5, 0.9, 0.999):
        assert white_variance(np.array([1.0, 0.0]), np.array([1.0, -a])) == pytest.approx(
            1.0 / (1.0 - a * a), rel=1e-9
        )
    # a pure gain and a two-tap moving average: d², and 1 + 1
    assert white_variance(np.array([3.0]), np.array([1.0])) == pytest.approx(9.0)
    assert white_variance(np.array([1.0, 1.0]), np.array([1.0, 0.0])) == pytest.approx(2.0)


def _ar2_variance(r: float, theta: float) -> float:
    """Σ h_k² of 1/(1 − 2r·cos θ·z⁻¹ + r²·z⁻²): poles r·e^{±jθ}."""
    c = math.cos(theta)
    return (1 + r * r) / ((1 - r * r) * ((1 + r * r) ** 2 - 4 * r * r * c * c))


def test_the_variances_of_many_transfers_are_each_ones_closed_form_and_its_own():
    """Second-order transfers with poles r·e^{±jθ} from well inside the circle to 0.999 of
    it, summed together: each row is its closed form (to 1e-9) and the very number that row
    gives alone (a row's arithmetic does not depend on the others, though they need from 2
    to 14 doublings)."""
    poles = [(r, t) for r in (0.1, 0.6, 0.95, 0.999) for t in (0.05, 1.0, 3.0)]
    den = np.array([[1.0, -2 * r * math.cos(t), r * r] for r, t in poles])
    num = np.tile([1.0, 0.0, 0.0], (len(poles), 1))
    together = white_variances(num, den)
    for k, (r, t) in enumerate(poles):
        assert together[k] == pytest.approx(_ar2_variance(r, t), rel=1e-9)
        assert together[k] == white_variance(num[k], den[k])


def test_the_largest_roots_of_many_polynomials_are_numpys():
    """Monic and not, with a root at 0 (a trailing zero), a leading zero, a constant: max |root|
    of each row, as `numpy.roots` finds it."""
    polys = np.array(
        [
            np.poly([0.5, -1.2, 0.3j, -0.3j]).real,
            [2.0, -1.0, 0.1, 0.0, 0.0],  # 2z²(z² − z/2 + 1/20)
            [0.0, 1.0, -0.7, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 3.0],
            np.poly([0.99, 0.99, -0.5, 0.2]),
        ]
    )
    expected = [np.abs(np.roots(p)).max(initial=0.0) for p in polys]
    assert largest_roots(polys) == pytest.approx(expected, rel=1e-12)
    assert largest_roots(polys)[[0, 2, 3]] == pytest.approx([1.2, 0.7, 0.0], rel=1e-9)


@pytest.mark.parametrize("sets", [[], ["sensing.rate=25", "plant.command_delay=0.03"]])
def test_the_noise_over_many_mu_is_each_mus_own(sets):
    """column3's noise RMS at 60 values of μ from half its root-locus edge to 1 s, all at once:
    each the number `noise_rms` gives at that μ alone (inf below the edge, where no stationary
    error exists), with the camera at the loop's rate and at 25 Hz behind 3 ticks."""
    s = load_scenario("formctl/scenarios/column3.yaml", sets)
    loops, noise = loops_of(s), noise_of(s)
    edge = s.time.dt / min(lp.critical_gain() for lp in loops)
    mu = np.geomspace(0.5 * edge, 1.0, 60).tolist()
    many = noise_rms_many(mu, s.time.dt, loops, noise)
    assert many == [noise_rms(m, s.time.dt, loops, noise) for m in mu]
    assert math.isinf(max(many[0])) and all(math.isfinite(x) for x in many[-1])


def _recursion(mu: float, delay: int, ticks: int, seed: int = 0) -> float:
    """The fast contour as formctl.kernels runs it, one channel, m constant, white pose noise
    of unit std: at tick k the filter sees the error Θ − m left by tick k − 1 − delay, less the
    noise's difference over dt; one low-pass stage; Θ += (dt/μ)·filtered. The std of Θ − m
    after a 2000-tick start."""
    a = math.exp(-DT / TAU)
    nu = np.random.default_rng(seed).normal(0.0, 1.0, ticks + 1)
    e = np.zeros(ticks + 1)  # e[k + 1]: the error after tick k
    s, g = 0.0, DT / mu
    for k in range(ticks):
        seen = e[k - delay] if k >= delay else 0.0
        s += (1 - a) * (-seen - (nu[k + 1] - nu[k]) / DT - s)
        e[k + 1] = e[k] + g * s
    return float(e[2000:].std())


@pytest.mark.parametrize(("mu", "delay"), [(0.0015, 0), (0.005, 0), (0.05, 0), (0.03, 2)])
def test_the_noise_gain_matches_a_monte_carlo_of_the_recursion(mu, delay):
    """Linear theory against 60,000 ticks of the recursion it describes: within 3 % (the
    sampling error of a standard deviation over ~60,000 correlated samples is ~1 %)."""
    loop = Loop.of(DT, "lowpass", TAU, command=delay)
    theory = loop.rms(DT / mu, loop.pose)
    assert _recursion(mu, delay, 60_000) == pytest.approx(theory, rel=0.03)


def test_the_noise_gain_is_unbounded_at_the_root_locus_edge_and_falls_with_mu():
    edge = stability_bound(DT, "lowpass", TAU)
    loop = Loop.of(DT, "lowpass", TAU)
    assert math.isinf(loop.rms(DT / (0.99 * edge), loop.pose))
    gains = [loop.rms(DT / (f * edge), loop.pose) for f in (1.01, 1.5, 3, 10, 100)]
    assert gains == sorted(gains, reverse=True) and gains[0] > 30 * gains[-1]
    # far from the edge Θ averages the differentiated noise over μ: σ_e ∝ 1/μ
    assert gains[-2] / gains[-1] == pytest.approx(10, rel=0.1)


def test_the_noise_bound_is_the_root_locus_without_noise_and_moves_up_with_it():
    edge = stability_bound(DT, "lowpass", TAU)
    loop = (Loop.of(DT, "lowpass", TAU),) * 2
    quiet = Noise((0.0, 0.0), (0.0, 0.0), 1, (0.035, 0.45), (0.5, 10.0), 18_000)
    assert noise_bound(edge, DT, loop, quiet) == edge
    bounds = [
        noise_bound(edge, DT, loop, Noise((xy, 0.003), (0, 0), 1, (0.035, 0.45), (0.5, 10), 18_000))
        for xy in (0.0001, 0.0005, 0.002)
    ]
    assert edge < bounds[0] < bounds[1] < bounds[2]
    # at the bound the expected extreme of |Θ_v| is the limit: 0.035 + √(2 ln N)·σ_v = 0.5
    n = Noise((0.0005, 0.003), (0, 0), 1, (0.035, 0.45), (0.5, 10), 18_000)
    sigma_v, _ = noise_rms(bounds[1], DT, loop, n)
    assert 0.035 + n.extreme * sigma_v == pytest.approx(0.5, rel=0.01)
    # a disturbance as large as the limit leaves no room at any μ
    full = Noise((0.0005, 0.003), (0, 0), 1, (0.5, 0.45), (0.5, 10), 18_000)
    assert math.isinf(noise_bound(edge, DT, loop, full))


def test_column3s_noise_sets_its_edge_and_the_simulator_agrees_with_the_theory():
    """column3 (0.5 mm, 3 mrad): the noise bound is 2.9× the root-locus one; a run at twice
    the bound has the Θ_v error RMS the theory gives, within 15 % (m's own slow variation
    and the nonlinear projection of the pose difference account for the rest)."""
    s = load_scenario("formctl/scenarios/column3.yaml", ["time.duration=20", "time.settle=5"])
    bound = mu_bound(s)
    assert bound == pytest.approx(2.9 * stability_bound(DT, "lowpass", TAU), rel=0.1)
    mu = 2 * bound
    run = load_scenario(
        "formctl/scenarios/column3.yaml",
        ["time.duration=20", "time.settle=5", f"controller.mu={mu}"],
    )
    (g,) = simulate([run], keep=False).summary()
    sigma_v, sigma_w = noise_rms(mu, DT, loops_of(run), noise_of(run))
    assert g["theta_residual_v_rms"] == pytest.approx(sigma_v, rel=0.15)
    assert g["theta_residual_omega_rms"] == pytest.approx(sigma_w, rel=0.15)


@pytest.mark.parametrize("delay", [0, 1, 2, 7, 100, 1000, 10_000])
def test_the_root_locus_of_an_integrator_with_delay_is_the_closed_form(delay):
    """(z − 1)·z^D + g = 0 (no filter, no lag) is stable while g < 2 sin(π / (2(2D + 1))):
    its roots reach the circle at ω = π/(2D + 1)."""
    g_star = 2.0 * math.sin(math.pi / (2 * (2 * delay + 1)))
    assert stability_bound(DT, "difference", TAU, delay=delay) == pytest.approx(
        DT / g_star, rel=1e-9
    )


@pytest.mark.parametrize(("kind", "tau", "lag"), [("lowpass", 0.03, 0.0), ("tracking", 0.01, 0.03)])
@pytest.mark.parametrize("delay", [0, 3, 13])
def test_the_critical_gain_is_where_the_roots_leave_the_circle(kind, tau, lag, delay):
    """Against the roots themselves: stable just below g*, unstable just above."""
    loop = Loop.of(DT, kind, tau, command=delay, lag=lag)
    g = loop.critical_gain()
    assert loop.stable(g * (1 - 1e-6)) and not loop.stable(g * (1 + 1e-6))


def _outer_recursion(g: float, dc: int, dp: int, a_c: float, lag: float, ticks: int) -> np.ndarray:
    """One channel as formctl.kernels runs it, noise off, m = 0.3 constant, Θ from 0: the camera
    sees x of dp ticks ago; the filter (one low-pass stage) sees fᵀF of the last command less
    the rate of the last two measured poses; Θ += g·filtered; fᵀF = −A_c·x̂; the wheels get the
    command of dc ticks ago through the lag (exact mean speed over the tick); x += dt·(V − m).
    Θ − m at every tick."""
    a = math.exp(-DT / TAU)
    b = math.exp(-DT / lag)
    beta = lag / DT * (1 - b)
    x, u, f = np.zeros(ticks + 1), np.zeros(ticks), np.zeros(ticks)
    theta = s = wheel = 0.0
    e = np.zeros(ticks)
    for k in range(ticks):
        seen = x[k - dp] if k >= dp else 0.0
        rate = (seen - (x[k - dp - 1] if k > dp else 0.0)) / DT
        s += (1 - a) * ((f[k - 1] if k else 0.0) - rate - s)
        theta += g * s
        f[k] = -a_c * seen
        u[k] = f[k] + theta
        command = u[k - dc] if k >= dc else 0.0
        mean = (1 - beta) * command + beta * wheel
        wheel = b * wheel + (1 - b) * command
        x[k + 1] = x[k] + DT * (mean - 0.3)
        e[k] = theta - 0.3
    return e


@pytest.mark.parametrize(
    ("a_c", "dc", "dp", "lag"),
    [(3.0, 3, 2, 0.03), (1.5, 0, 4, 0.005), (0.5, 1, 0, 0.02), (1.5, 0, 0, 0.02)],
)
def test_the_outer_loop_moves_the_critical_gain_as_the_recursion_does(a_c, dc, dp, lag):
    """(22) against the recursion it is derived from: 2 % below its g* the error decays, 2 %
    above it grows; the contour alone (23) puts g* 2 % to 37 % higher in these cases (the motor
    lag alone, without delay, 5 %)."""
    loop = Loop.of(DT, "lowpass", TAU, command=dc, pose=dp, lag=lag, outer=a_c)
    g = loop.critical_gain()
    alone = Loop.of(DT, "lowpass", TAU, command=dc, pose=dp, lag=lag).critical_gain()
    assert alone > 1.02 * g
    for f, grows in ((0.98, False), (1.02, True)):
        e = np.abs(_outer_recursion(f * g, dc, dp, a_c, lag, 20_000))
        assert (e[15_000:].max() > e[5_000:10_000].max()) == grows


def test_without_delay_or_lag_the_outer_loop_leaves_the_edge_where_it_was():
    """Without delay or lag the roots cross at z = −1, where (22) reduces to (23)."""
    alone = stability_bound(DT, "lowpass", TAU)
    for a_c in (0.15, 1.5, 3.0, 30.0):
        assert stability_bound(DT, "lowpass", TAU, outer=(0.5, a_c)) == pytest.approx(
            alone, rel=1e-6
        )


def test_a_long_loops_noise_gain_is_the_lyapunov_sum_by_its_spectrum(monkeypatch):
    """Beyond NOISE_MAX_DEGREE `Loop.rms` integrates |H|² over frequency: 70 ticks of delay at
    0.9 g*, the same RMS as the Lyapunov sum to 1e-4, for pose noise held for 3 ticks and
    wheel noise."""
    import formctl.stability.loop as st

    loop = Loop.of(DT, "lowpass", TAU, command=50, pose=20, lag=0.01, outer=0.01)
    g = 0.9 * loop.critical_gain()
    assert loop.degree > st.NOISE_MAX_DEGREE
    spectral = (loop.rms(g, loop.pose, 3), loop.rms(g, loop.wheel))
    monkeypatch.setattr(st, "NOISE_MAX_DEGREE", 10**6)
    exact = (loop.rms(g, loop.pose, 3), loop.rms(g, loop.wheel))
    assert spectral == pytest.approx(exact, rel=1e-4)
    assert math.isinf(loop.rms(1.01 * loop.critical_gain(), loop.wheel))
