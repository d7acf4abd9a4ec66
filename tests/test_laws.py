"""controller.law: the paper's Θ, integral action and the baseline, side by side in one batch."""

import numpy as np
import pytest

from formctl.controller import Controller, ControllerParams
from formctl.errors import InputError
from formctl.experiments.drive import check_mu
from formctl.experiments.run import parse_laws, variants_of
from formctl.loop.runner import simulate
from formctl.planning import References
from formctl.plant import ki_bound
from formctl.scenario import load_scenario
from formctl.stability import integral_characteristic, integral_critical

QUIET = ["sensing.noise_xy=0", "sensing.noise_psi=0"]
#: A constant m on every robot, on a straight path (the sinusoid of amplitude 0).
BIAS = ["disturbance.robots=[{v: {bias: 0.02}, omega: {bias: 0.3}}]", "trajectory.amplitude=0"]
SHORT = ["time.duration=6", "time.settle=3"]


def test_adaptive_false_is_the_alias_of_law_none_and_law_wins_over_true():
    assert load_scenario(None, ["controller.adaptive=false"]).controller.law == "none"
    s = load_scenario(None, ["controller.adaptive=true", "controller.law=integral"])
    assert (s.controller.law, s.controller.adaptive) == ("integral", False)
    assert load_scenario(None, ["controller.law=none"]).controller.adaptive is False


def test_law_none_reproduces_the_baseline_in_a_batch_of_every_law():
    s = load_scenario(None, SHORT)
    names, pair = variants_of(s)  # the default run: the scenario and its baseline
    names3, three = variants_of(s, laws=["adaptive", "integral", "none"])
    assert (names, names3) == (["adaptive", "baseline"], ["adaptive", "integral", "baseline"])
    ts2 = simulate(pair).timeseries_columns(names)
    ts3 = simulate(three).timeseries_columns(names3)
    for variant in ("adaptive", "baseline"):
        rows2 = ts2["variant"] == variant
        rows3 = ts3["variant"] == variant
        for key in ts2:
            assert np.array_equal(ts2[key][rows2], ts3[key][rows3]), (variant, key)


def test_the_integral_law_removes_a_constant_disturbances_steady_error():
    """Without compensation a constant m_v leaves the lag m_v/A_xx = 0.02/0.5 = 40 mm behind the
    reference (the proportional law's steady error; m_v alone, so no lateral error adds to it);
    integral action drives the error to zero and its integrator to m (the integral's only
    steady state with zero error), m_ω = 0.3 rad/s included. The forward channel is
    s² + A_xx·s + k_i: at k_i = 30 s⁻² its transient (≈ m_v/√k_i = 3.7 mm) decays as
    e^{−A_xx·t/2} = e^{−t/4}, to 7 µm by t = 25 s, for the leader; a follower's reference
    moves with the leader's position, so its error is that mode driven by itself, t·e^{−t/4}:
    still 0.5 mm at 25 s."""
    run = QUIET + ["trajectory.amplitude=0", "time.duration=30", "time.settle=25"]
    both = load_scenario(None, [*run, BIAS[0]])
    v_only = load_scenario(None, [*run, "disturbance.robots=[{v: {bias: 0.02}}]"])
    integral = variants_of(both, laws=["integral"])[1]
    none = variants_of(v_only, laws=["none"])[1]
    r = simulate(integral + none)
    got_integral, got_none = r.summary()
    assert got_none["formation_error_max_m"] == pytest.approx(0.04, rel=0.02)
    assert got_none["leader_tracking_error_max_m"] == pytest.approx(0.04, rel=0.02)
    assert got_integral["leader_tracking_error_max_m"] < 5e-5
    assert got_integral["formation_error_max_m"] < 0.02 * got_none["formation_error_max_m"]
    ts = r.timeseries(["integral", "baseline"])
    end = ts[(ts["variant"] == "integral") & (ts["t"] > 29.0)]
    leader = end[end["robot"] == 0]
    assert leader["theta_v"].to_numpy() == pytest.approx(0.02, abs=2e-4)
    assert leader["theta_omega"].to_numpy() == pytest.approx(0.3, abs=3e-3)
    assert end["theta_v"].to_numpy() == pytest.approx(0.02, rel=0.1)  # the followers' t·e^{−t/4}


def _controller(ki: float, limit: float) -> Controller:
    p = ControllerParams(
        A=np.diag([0.5, 0.5, 1.5])[None],
        mu=np.array([0.05]),
        adaptive=np.array([False]),
        feedforward=np.array([False]),
        order=1,
        tau=np.array([0.03]),
        theta_limit=np.array([[10.0, 100.0]]),
        diverge_error=np.array([10.0]),
        wheel_radius=np.full((1, 1), 0.0205),
        axle=np.full((1, 1), 0.053),
        wheel_limit=np.full((1, 1), limit),
        steps_per_rev=np.full((1, 1), 1000.0),
        law=np.array([2]),
        ki=np.array([ki]),
    )
    return Controller(p, 1)


def _refs(x: float) -> References:
    data = np.zeros((7, 1, 1))
    data[0] = x  # the reference x metres ahead along +x, heading 0
    return References(data)


@pytest.mark.parametrize("limit", [1e6, 1000.0])
def test_the_integrator_steps_by_ki_dt_e_and_stops_while_the_wheels_saturate(limit):
    """Θ_k = Θ_{k−1} + k_i·dt·e: 0.1 m of along-track error at k_i = 30, dt = 10 ms adds 0.03 m/s
    a tick. A command of A_xx·e = 0.05 m/s is within the e-puck's 0.129 m/s; 1 m of error asks
    for 0.5 m/s, saturated at 1000 steps/s: the tick after, Θ does not move."""
    pose = np.zeros((1, 1, 3))
    c = _controller(30.0, limit)
    e = 1.0 if limit < 1e5 else 0.1
    c.step(pose, _refs(e), 0.01, 0.0)
    assert c.theta[0, 0, 0] == pytest.approx(30.0 * 0.01 * e)
    c.step(pose, _refs(e), 0.01, 0.01)
    grown = 2 * 30.0 * 0.01 * e if limit > 1e5 else 30.0 * 0.01 * e
    assert c.theta[0, 0, 0] == pytest.approx(grown)


def test_laws_are_named_once_each():
    assert parse_laws("adaptive, integral,none") == ["adaptive", "integral", "none"]
    for bad in ("adaptive,pid", "", "none,none"):
        with pytest.raises(InputError, match="--laws"):
            parse_laws(bad)


def _edge_runs(delay_ticks: int, factors: list[float]) -> tuple[float, list[float]]:
    """The growth of one robot's along-track error from t = 5–10 s to 15–20 s at k_i =
    factor × the predicted edge (`ki_bound`), its loop excited by a constant m_v = 10 mm/s on a
    straight path, noise off: below the edge the integral's oscillation decays, above it grows
    (the detector does not see that slow growth; a diverged run counts as growing)."""
    sets = QUIET + [
        "trajectory.amplitude=0",
        "formation.robots=1",
        "time.duration=20",
        "time.settle=5",
        f"plant.command_delay={delay_ticks * 0.01}",
        "controller.law=integral",
        "disturbance.robots=[{v: {bias: 0.01}}]",
    ]
    predicted = ki_bound(load_scenario(None, sets))
    scenarios = [load_scenario(None, [*sets, f"controller.ki={predicted * f}"]) for f in factors]
    r = simulate(scenarios)
    names = [f"k{i}" for i in range(len(factors))]
    ts = r.timeseries_columns(names)
    growth = []
    for name, summary in zip(names, r.summary(), strict=True):
        mine = ts["variant"] == name
        t = ts["t"][mine]
        e = np.hypot(ts["x"][mine] - ts["x_ref"][mine], ts["y"][mine] - ts["y_ref"][mine])
        early, late = e[(t > 5) & (t <= 10)], e[t > 15]
        if summary["diverged"] or not len(late):
            growth.append(np.inf)
        else:
            growth.append(float(late.max() / early.max()))
    return predicted, growth


@pytest.mark.parametrize(("ticks", "edge"), [(0, 39600.0), (2, 24.84), (5, 9.889)])
def test_the_integral_laws_edge_in_ki_is_where_25_predicts(ticks, edge):
    """(25) on column3's forward channel (A_xx = 0.5, dt = 10 ms): k_i* = 24.8 s⁻² at 2 ticks,
    close to the continuous A_xx/(D·dt) = 25, 9.9 at 5 (10); without delay the roots cross at
    z = −1, first in the heading channel (26): 3.96·10⁴ s⁻², against the forward channel's
    2(2 − c)/dt² = 3.99·10⁴.
    The simulated loop decays at 0.9 k_i* and grows at 1.1 k_i*: the edge within 10 %."""
    predicted, (below, above) = _edge_runs(ticks, [0.9, 1.1])
    assert predicted == pytest.approx(edge, rel=1e-3)
    assert below < 1.0 < above


def test_26_is_the_heading_loops_own_recursion():
    """(26) against the heading channel's recursion written out (the law of the kernel on
    model (1) linearised about straight motion at v): e = ψ_r − ψ̂, ψ_r = −A_yy·y/v,
    Θ += k_i·dt·e, ω = A_ψψ·e − A_yy·ψ̂ + Θ, D ticks late; the arc's chord along the mean
    heading. At 0.97 and 1.03 k_i* the recursion's error decays and grows as (26)'s roots
    say."""
    dt, D, a_psi, a_yy, v = 0.01, 2, 1.5, 0.5, 0.06
    kappa = integral_critical(dt, D, 0, 0.0, a_psi, a_yy)
    ki_star = kappa / dt**2
    assert ki_star == pytest.approx(73.3, rel=1e-3)  # above the forward channel's 24.8

    def growth(ki: float) -> float:
        psi = y = theta = 0.0
        sent = [0.0] * (D + 1)
        e_abs = []
        for _ in range(4000):
            e = -a_yy * y / v - psi
            theta += ki * dt * e
            sent.append(a_psi * e - a_yy * psi + theta)
            new = psi + dt * (sent[-1 - D] - 0.1)
            y += v * dt * (psi + new) / 2
            psi = new
            e_abs.append(abs(e))
        return max(e_abs[3000:]) / max(e_abs[1000:2000])

    for f in (0.97, 1.03):
        root = np.abs(np.roots(integral_characteristic(dt, f * ki_star, D, 0, 0.0, a_psi, a_yy)))
        assert (root.max() < 1.0) == (f < 1.0)
        assert (growth(f * ki_star) < 1.0) == (f < 1.0)


def test_drive_warns_when_ki_is_near_the_integral_laws_edge():
    """A real link has at least one tick of delay: column3's forward edge (25) at one tick is
    49.75 s⁻² (≈ A_xx/dt = 50), so k_i = 40 leaves too little margin and k_i = 30 does not."""
    notices: list[str] = []
    check_mu(load_scenario(None, ["controller.law=integral", "controller.ki=40"]), notices.append)
    (text,) = notices
    assert "1 tick(s) of delay" in text and "above ki = 49.8 1/s^2" in text
    check_mu(load_scenario(None, ["controller.law=integral", "controller.ki=30"]), notices.append)
    assert len(notices) == 1
