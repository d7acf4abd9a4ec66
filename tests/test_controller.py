"""The adaptive law: Θ → m (eq. 11), the discrete stability bound, offsets steered out."""

import numpy as np
import pytest

from formctl.experiments.run import variants_of
from formctl.loop.runner import simulate
from formctl.planning import References
from formctl.scenario import load_scenario
from formctl.stability import stability_bound

QUIET = ["sensing.noise_xy=0", "sensing.noise_psi=0"]


def run(sets, baseline=False):
    s = load_scenario(None, sets)
    names, scen = variants_of(s, baseline)
    r = simulate(scen)
    return s, names, r, r.timeseries(names)


def test_theta_converges_to_a_constant_disturbance_as_eq_11_predicts():
    bias = ["disturbance.robots=[{v: {bias: 0.02}, omega: {bias: 0.3}}]"]
    s, _, r, ts = run(QUIET + bias + ["time.duration=10", "time.settle=2"])
    end = ts[ts["t"] > 9.0]
    assert end["theta_v"].to_numpy() == pytest.approx(0.02, abs=1e-5)
    assert end["theta_omega"].to_numpy() == pytest.approx(0.3, abs=1e-4)
    # The fast contour is fast: within 10 μ of the start Θ has covered 95 % of m.
    early = ts[(ts["robot"] == 0) & (ts["t"] >= 10 * s.controller.mu)].iloc[0]
    assert early["theta_v"] > 0.95 * 0.02


def test_without_theta_a_constant_disturbance_leaves_a_tracking_error():
    bias = ["disturbance.robots=[{v: {bias: 0.02}, omega: {bias: 0.3}}]"]
    _, names, r, _ = run(QUIET + bias + ["time.duration=20", "time.settle=10"], baseline=True)
    adaptive, baseline = r.summary()
    assert adaptive["path_deviation_max_m"] < 1e-4
    assert baseline["formation_error_max_m"] > 0.01  # ~ m_v / a = 0.04 m of lag


def test_stability_bound_without_filter_is_half_a_tick():
    assert stability_bound(0.01, "difference", 0.03) == pytest.approx(0.005, rel=1e-6)
    # A filter stage adds lag; the bound it predicts is checked against simulation below.
    assert stability_bound(0.01, "lowpass", 0.03) > 0


@pytest.mark.parametrize("kind", ["difference", "lowpass"])
def test_predicted_bound_separates_stable_from_diverged(kind):
    mu_min = stability_bound(0.01, kind, 0.03)
    base = QUIET + [
        f"controller.differentiator.kind={kind}",
        "time.duration=6",
        "time.settle=3",
        "disturbance.robots=[{v: {bias: 0.02}, omega: {bias: 0.3}}]",
    ]
    stable = run(base + [f"controller.mu={mu_min * 1.25}"])[2].summary()[0]
    unstable = run(base + [f"controller.mu={mu_min * 0.8}"])[2].summary()[0]
    assert not stable["diverged"]
    assert unstable["diverged"] and unstable["diverged_at_s"] < 6


def test_lateral_and_heading_offsets_at_start_are_steered_out():
    start = [
        "robots=[{initial: [0.0, 0.06, 0.5]}, {initial: [-0.2, -0.05, -0.4]}]",
        "formation.robots=2",
        "disturbance.robots=[]",
    ]
    _, _, r, ts = run(QUIET + start + ["time.duration=30", "time.settle=20"])
    first = ts[ts["t"] == 0.0]["formation_error"].max()
    assert first > 0.05
    assert r.summary()[0]["path_deviation_max_m"] < 1e-3
    assert r.summary()[0]["formation_error_max_m"] < 1e-3


def test_full_matrix_A_equal_to_the_diagonal_gives_the_same_run():
    sets = ["time.duration=5", "time.settle=1"]
    _, _, _, diag = run(sets)
    _, _, _, full = run(sets + ["controller.A=[[0.5, 0, 0], [0, 0.5, 0], [0, 0, 1.5]]"])
    assert np.array_equal(diag[["x", "y", "psi"]].to_numpy(), full[["x", "y", "psi"]].to_numpy())


def _one_robot_controller():
    from formctl.controller import Controller
    from formctl.loop.runner import build_batch

    s = load_scenario(None, QUIET + ["formation.robots=1", "time.duration=2", "time.settle=1"])
    batch = build_batch([s])
    c = Controller(batch.params, 1)
    batch.planner.reset(batch.initial[:, 0, 0], batch.initial[:, 0, 1])
    return batch, c


def test_stale_poses_pause_the_tuning_law():
    batch, c = _one_robot_controller()
    pose = batch.initial.copy()
    ref = batch.planner.plan(0.0, pose[:, 0, 0], pose[:, 0, 1])
    c.step(pose, ref, 0.01, 0.0)
    moved = pose + np.array([0.0005, 0.0, 0.0])  # a motion unlike the command: Θ would react
    c.step(moved, ref, 0.01, 0.01, fresh=np.zeros((1, 1), bool))
    assert np.all(c.theta == 0.0)
    c.step(moved, ref, 0.01, 0.02)  # first fresh pose after a stale one: still no difference
    assert np.all(c.theta == 0.0)
    c.step(moved + np.array([0.0005, 0.0, 0.0]), ref, 0.01, 0.03)
    assert np.any(c.theta != 0.0)


def test_what_the_backend_applied_is_what_12_compares_with():
    batch, c = _one_robot_controller()
    pose = batch.initial.copy()
    ref = batch.planner.plan(0.0, pose[:, 0, 0], pose[:, 0, 1])
    c.step(pose, ref, 0.01, 0.0)
    c.applied(np.zeros((1, 1, 2)))  # the robot was held at zero ...
    c.step(pose, ref, 0.01, 0.01)  # ... and did not move: nothing to adapt to
    assert np.all(c.theta == 0.0)


def _heading_reference(A, ref, p):
    """ψ_r = atan2(F) of F = ẋ_r + A_xy(p_r − p), the direction the law steers to."""
    F = ref[2:4] + A[:2, :2] @ (ref[:2] - p)
    return np.arctan2(F[1], F[0])


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.03, -0.02), (-0.05, 0.04)])
def test_heading_rate_feedforward_is_the_derivative_of_the_heading_reference(offset):
    batch, c = _one_robot_controller()
    A = batch.params.A[0]
    # A lane point moving at 0.1 m/s heading 0.3 rad and turning at κṡ = 0.4 rad/s.
    speed, heading, kappa_rate = 0.1, 0.3, 0.4
    lane = np.array([0.2, 0.1])
    rows = np.zeros((7, 1, 1))
    rows[0:2, 0, 0] = lane
    rows[2:4, 0, 0] = speed * np.array([np.cos(heading), np.sin(heading)])
    rows[4, 0, 0], rows[5, 0, 0] = heading, kappa_rate
    p = lane + np.array(offset)
    psi = heading - 0.2 if any(offset) else heading
    c.step(np.array([[[p[0], p[1], psi]]]), References(rows), 0.01, 0.0)
    out = rows[:, 0, 0]
    psi_r = float(c.psi_ref[0, 0])
    assert psi_r == pytest.approx(_heading_reference(A, out, p), abs=1e-12)
    rate_ff = float(c.F_psi[0, 0]) - A[2, 2] * (psi_r - psi)

    # Central difference of ψ_r along the lane's motion and the motion the law commands,
    # ṗ = f fᵀF with Θ = m (model (1), before the wheel-speed limit): the lane point moves at
    # ẋ_r, its velocity turns at κṡ.
    f = np.array([np.cos(psi), np.sin(psi)])
    F = out[2:4] + A[:2, :2] @ (out[:2] - p) + A[:2, 2] * (psi_r - psi)
    u_v = float(f @ F)
    ahead = []
    for h in (-1e-5, 1e-5):
        moved = out.copy()
        moved[0:2] = lane + h * out[2:4]
        turn = heading + h * kappa_rate
        moved[2:4] = speed * np.array([np.cos(turn), np.sin(turn)])
        ahead.append(_heading_reference(A, moved, p + h * u_v * f))
    assert rate_ff == pytest.approx((ahead[1] - ahead[0]) / 2e-5, rel=1e-5, abs=1e-9)
    if not any(offset):
        assert rate_ff == pytest.approx(kappa_rate, rel=1e-12)  # on the lane: the lane's κṡ
