"""The plant beyond model (1): each term against the number physics gives it, the fused loop
against the per-tick loop, steps and ramps of m(t), the delay-aware stability bound and the
latency compensation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formctl.disturbance import Disturbance
from formctl.loop.runner import build_batch, recorder, run_loop, simulate, simulator
from formctl.plant import mu_bound
from formctl.regime import UNSTABLE, classify
from formctl.scenario import load_scenario
from formctl.stability import stability_bound

MPS = 2 * math.pi * 0.0205 / 1000  # metres per wheel step of an e-puck2


def _quiet(*sets: str) -> list[str]:
    """A one-robot scenario without disturbance or noise, plus the overrides."""
    return [
        "formation.robots=1",
        "disturbance.robots=[]",
        "sensing.noise_xy=0",
        "sensing.noise_psi=0",
        "time.duration=2",
        "time.settle=1",
        "robots=[{initial: [0, 0, 0]}]",
        *sets,
    ]


def _drive(sets: list[str], command, ticks: int = 100):
    """Step the simulator open loop: command(k) → (v, ω); returns true and measured poses
    (ticks + 1, 3) and the wheels' speeds after each tick (ticks, 2) [steps/s]."""
    s = load_scenario(None, _quiet(*sets))
    sim = simulator(build_batch([s]))
    obs = sim.reset()
    true, meas, wheels = [obs.true_poses[0, 0]], [obs.poses[0, 0]], []
    for k in range(ticks):
        obs = sim.step(np.array(command(k), float).reshape(1, 1, 2))
        true.append(obs.true_poses[0, 0])
        meas.append(obs.poses[0, 0])
        wheels.append(sim.plant.wheel[0, 0].copy())
    return np.array(true), np.array(meas), np.array(wheels)


def _step_command(k: int) -> tuple[float, float]:
    return (0.05, 0.3) if k >= 10 else (0.0, 0.0)


@pytest.mark.parametrize("d", [1, 4])
def test_a_command_delay_of_d_ticks_shifts_the_motion_by_d_ticks(d):
    ideal, _, _ = _drive(["plant.wheel_noise=1e-300"], _step_command)  # active plant, no delay
    late, _, _ = _drive([f"plant.command_delay={d * 0.01}"], _step_command)
    np.testing.assert_allclose(late[d:], ideal[: len(ideal) - d], atol=1e-12)
    assert np.abs(late[d:] - ideal[d:]).max() > 1e-4  # the delay did something


def test_a_pose_delay_of_d_ticks_shows_the_pose_of_d_ticks_ago():
    d = 3
    true, meas, _ = _drive([f"plant.pose_delay={d * 0.01}"], _step_command)
    np.testing.assert_allclose(meas[d:], true[: len(true) - d], atol=1e-15)


def test_a_motor_lag_of_tau_reaches_63_percent_at_tau():
    tau = 0.2  # 20 ticks of 10 ms
    _, _, wheels = _drive([f"plant.actuator_tau={tau}"], lambda k: (0.05, 0.0), ticks=40)
    target = 0.05 / MPS
    assert wheels[19, 0] == pytest.approx(target * (1 - math.exp(-1)), rel=1e-9)
    assert wheels[39, 0] == pytest.approx(target * (1 - math.exp(-2)), rel=1e-9)


def test_quantised_wheel_commands_are_whole_steps_per_second():
    rng = np.random.default_rng(3)
    cmds = rng.uniform([-0.1, -2.0], [0.1, 2.0], (50, 2))
    _, _, wheels = _drive(["plant.wheel_quantum=1"], lambda k: cmds[k], ticks=50)
    assert np.array_equal(wheels, np.rint(wheels))
    left = (cmds[:, 0] - cmds[:, 1] * 0.053 / 2) / MPS
    assert np.abs(wheels[:, 0] - left).max() <= 0.5  # the nearest whole step


@pytest.mark.parametrize(
    "where",
    [
        "plant.efficiency=[{v: {bias: 0.7}}]",
        "plant.efficiency=[{left: {bias: 0.7}, right: {bias: 0.7}}]",
    ],
)
def test_an_efficiency_of_0_7_scales_the_applied_speed(where):
    true, _, _ = _drive([where], lambda k: (0.05, 0.0), ticks=100)
    assert true[-1, 0] == pytest.approx(0.7 * 0.05 * 1.0, rel=1e-12)  # 1 s at 70 % of 5 cm/s


def test_a_stepped_efficiency_loss_starts_at_its_time():
    sets = ["plant.efficiency=[{v: {steps: [{time: 0.5, amplitude: -0.5}]}}]"]
    true, _, _ = _drive(sets, lambda k: (0.04, 0.0), ticks=100)
    assert true[50, 0] == pytest.approx(0.04 * 0.5, rel=1e-12)
    assert true[100, 0] - true[50, 0] == pytest.approx(0.5 * 0.04 * 0.5, rel=1e-12)


def test_slip_moves_a_robot_sideways_at_the_given_rate():
    true, _, _ = _drive(["plant.slip=[{bias: 0.01}]"], lambda k: (0.0, 0.0), ticks=100)
    assert true[-1, 1] == pytest.approx(0.01 * 1.0, rel=1e-12)  # left of heading 0 is +y
    assert abs(true[-1, 0]) < 1e-15
    # Turning on the spot at ω, the sideways velocity draws a circle of radius 0.01/ω about
    # (−0.01/ω, 0).
    true, _, _ = _drive(["plant.slip=[{bias: 0.01}]"], lambda k: (0.0, 1.0), ticks=300)
    assert np.allclose(np.hypot(true[:, 0] + 0.01, true[:, 1]), 0.01, atol=1e-12)


def test_wheel_noise_has_the_given_spread():
    true, _, _ = _drive(["plant.wheel_noise=40"], lambda k: (0.0, 0.0), ticks=3000)
    dpsi = np.diff(true[:, 2]) / 0.01  # ω = d(n_r − n_l)/L: std d·σ·√2/L
    assert dpsi.std() == pytest.approx(MPS * 40 * math.sqrt(2) / 0.053, rel=0.06)


def test_steps_and_ramps_of_m_in_the_kernel_match_their_numpy_twin():
    s = load_scenario(
        None,
        [
            "formation.robots=2",
            "disturbance.robots=[{v: {bias: 0.01, steps: [{time: 0.3, amplitude: 0.02}]}, "
            "omega: {ramps: [{start: 0.1, duration: 0.5, amplitude: 0.4}], "
            "harmonics: [{amplitude: 0.1, frequency: 0.5}]}}]",
        ],
    )
    d = Disturbance.build([s.disturbance], 2)
    offsets = np.array([0.0025, 0.0075])
    mv, mw = d.block(0.0, 0.01, offsets, 100)
    t = np.arange(100)[:, None] * 0.01 + offsets
    want = d(t)  # (T, S, B, N, 2)
    np.testing.assert_allclose(mv, want[..., 0], atol=1e-12)
    np.testing.assert_allclose(mw, want[..., 1], atol=1e-12)
    assert mv[40, 0, 0, 0] == pytest.approx(0.03) and mv[20, 0, 0, 0] == pytest.approx(0.01)
    assert mw[90, 0, 0, 0] == pytest.approx(0.4 + 0.1 * math.sin(2 * math.pi * 0.5 * 0.9025))


def test_the_fused_loop_and_the_per_tick_loop_agree_with_a_plant():
    s = load_scenario(
        "formctl/scenarios/column3.yaml",
        [
            "time.duration=3",
            "time.settle=1",
            "plant.command_delay=0.03",
            "plant.pose_delay=0.02",
            "plant.actuator_tau=0.02",
            "plant.wheel_quantum=1",
            "plant.wheel_noise=5",
            "plant.efficiency=[{v: {bias: 0.8}, right: {harmonics: [{amplitude: 0.1, "
            "frequency: 1}]}}]",
            "plant.slip=[{bias: 0.002}]",
            "controller.predict=true",
        ],
    )
    fused = simulate([s], keep=True).timeseries(["adaptive"])
    batch = build_batch([s])
    tick = run_loop(batch, simulator(batch), recorder(batch, True), s.time.ticks)
    assert fused.equals(tick.timeseries(["adaptive"]))


def _oscillates(s) -> bool:
    """Whether the fast contour of scenario s diverges or settles into a limit cycle
    (`formctl.regime.classify`)."""
    g = simulate([s], keep=False).summary()[0]
    return classify(s, g) in UNSTABLE


@pytest.mark.parametrize("delay", [0.0, 0.02, 0.05])
def test_the_fast_contour_turns_unstable_within_25_percent_of_the_bound(delay):
    """With delay the root locus sets the edge; without, the pose noise does (column3's 0.5 mm
    and 3 mrad per frame drive |Θ_v| past its 0.5 m/s limit at 2.9× the root-locus edge)."""
    base = ["time.duration=20", "time.settle=10", f"plant.command_delay={delay}"]
    s = load_scenario("formctl/scenarios/column3.yaml", base)
    bound = mu_bound(s)
    root_locus = stability_bound(0.01, "lowpass", 0.03, delay=round(delay / 0.01), outer=(0.5, 2.0))
    if delay:
        assert bound == pytest.approx(root_locus, rel=0.05)  # the delay dominates the noise
    else:
        assert bound > 2 * root_locus
    assert not _oscillates(
        load_scenario("formctl/scenarios/column3.yaml", [*base, f"controller.mu={1.25 * bound}"])
    )
    assert _oscillates(
        load_scenario("formctl/scenarios/column3.yaml", [*base, f"controller.mu={0.75 * bound}"])
    )


def test_latency_compensation_recovers_the_undelayed_range():
    base = ["time.duration=20", "time.settle=10", "plant.pose_delay=0.06"]
    s = load_scenario("formctl/scenarios/column3.yaml", [*base, "controller.mu=0.02"])
    assert mu_bound(s) > 0.04  # 6 ticks of camera delay: μ = 0.02 is far below the bound
    assert _oscillates(s)
    p = load_scenario(
        "formctl/scenarios/column3.yaml", [*base, "controller.mu=0.02", "controller.predict=true"]
    )
    assert mu_bound(p) < 0.005
    assert not _oscillates(p)


@pytest.mark.parametrize("delay", [0.05, 0.1])
def test_the_predicted_law_aims_where_the_state_will_be(delay):
    """With ``predict`` the law (6) acts on the pose carried forward to the time the new command
    arrives, command_delay from now; its reference is carried there too. Had it stayed at now,
    every robot would settle delay × speed behind its reference along the path (3 and 6 mm at
    0.06 m/s: measured 3.000 and 6.001 mm before the reference was carried ahead). m and the
    pose noise are off, so nothing else moves the robots along the path."""
    s = load_scenario(
        "formctl/scenarios/column3.yaml",
        [
            "time.duration=30", "time.settle=10", "disturbance.scale=0", "sensing.noise_xy=0",
            "sensing.noise_psi=0", "controller.mu=0.1", "controller.predict=true",
            f"plant.command_delay={delay}",
        ],
    )  # fmt: skip
    ts = simulate([s], keep=True).timeseries(["adaptive"])
    ts = ts[ts.t >= s.time.settle]
    lag = delay * s.trajectory.speed
    for robot, q in ts.groupby("robot"):
        along = (q.x - q.x_ref) * np.cos(q.psi_ref) + (q.y - q.y_ref) * np.sin(q.psi_ref)
        assert abs(along.mean()) < 0.05 * lag, robot  # measured: about 3 % of it


def test_the_bound_grows_with_delay_and_lag_and_is_dt_over_2_without_either():
    assert stability_bound(0.01, "difference", 1.0) == pytest.approx(0.005, rel=1e-9)
    # One tick of delay without filter: (z − 1)z + g = 0 is stable while g < 1.
    assert stability_bound(0.01, "difference", 1.0, delay=1) == pytest.approx(0.01, rel=1e-9)
    b = [stability_bound(0.01, "lowpass", 0.03, delay=d) for d in (0, 2, 5, 10)]
    assert b == sorted(b)
    assert stability_bound(0.01, "lowpass", 0.03, lag=0.03) > b[0]


def test_sharp_corner_deviation_is_the_distance_from_the_whole_lane():
    """Exact distance from the lane of a sharp polyline, against brute force over every
    segment of the sampled lane, for random points near its corners."""
    from formctl import kernels
    from formctl.scenario import TrajectoryConfig
    from formctl.trajectory import PathTable

    cfg = TrajectoryConfig(
        kind="polyline", points=[(0, 0), (1.2, 0), (2, 0.8), (3.2, 0.8), (4, 0)], corner_radius=0
    )
    paths = PathTable.build([TrajectoryConfig(), cfg], before=0.5, after=0.5)
    path = paths.kernel_args()
    row = int(paths.rows(1))
    assert paths.knot_ptr[2] - paths.knot_ptr[1] >= 2 + 2 * 3  # ends and both sides of 3 corners
    seg = paths.table[row : row + paths.M]
    rng = np.random.default_rng(5)
    corners = np.array([(1.2, 0), (2, 0.8), (3.2, 0.8)])
    for left in (0.0, 0.2, -0.15):
        lane = seg[:, :2] + left * np.column_stack([-seg[:, 5], seg[:, 4]])
        a, b = lane[:-1], lane[1:]
        for p in corners[rng.integers(0, 3, 60)] + rng.normal(0, 0.05, (60, 2)):
            u = b - a
            w = np.clip(((p - a) * u).sum(1) / np.maximum((u * u).sum(1), 1e-300), 0, 1)
            brute = np.hypot(*(p - a - w[:, None] * u).T).min()
            got = kernels.path_distance(path, row, p[0], p[1], 1.0, left)
            assert got == pytest.approx(brute, abs=1e-12)
    # A smooth path keeps the Newton projection (no knots).
    assert paths.knot_ptr[1] == 0
