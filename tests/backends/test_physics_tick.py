"""The compiled period of the physics backend (`formctl.backends.physics_tick`) against its numpy
twins: the robot backend's wheel commander (`formctl.backends.epuck.wheels.WheelCommander` with
`formctl.kinematics`), numpy's quaternion → heading, and a whole closed-loop run stepped the
numpy way, one MuJoCo call per variant and substep with the disturbance evaluated tick by tick.

Tolerance: none. Both sides do the same IEEE operations in the same order (no fast-math), so
they agree to the last bit; a difference of one ulp in a wheel target can move a wheel speed
across a rounding edge of whole steps/s, after which the rigid bodies part ways.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from formctl.backends import physics_tick
from formctl.backends.epuck.wheels import WheelCommander
from formctl.backends.physics import PhysicsBackend, _yaw, physics_backend
from formctl.errors import RunError
from formctl.experiments.run import variants_of
from formctl.kinematics import wheels_to_unicycle
from formctl.loop.runner import build_batch, recorder, run_loop
from formctl.scenario import load_scenario

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[2]
R, L, SPR = 0.0205, 0.053, 1000.0  # e-puck2 [m, m, steps/rev]


def _commander_pair(n: int, limit: np.ndarray, accel_v: float, accel_w: float, h: float):
    r, axle, spr = np.full(n, R), np.full(n, L), np.full(n, SPR)
    twin = WheelCommander(r, axle, spr, limit, accel_v, accel_w, h)
    args = (r, axle, spr, np.minimum(limit, 1100.0), accel_v * h, accel_w * h)
    return twin, args


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wheel_targets_are_the_wheel_commanders(seed):
    """B = 3 variants × N = 4 robots, S = 3 substeps, 200 periods of random commands beyond the
    wheel limit (0.129 m/s at 1000 steps/s: saturated) and the rate limits (20 m/s², 400 rad/s²
    over 5 ms: 0.1 m/s, 2 rad/s a substep), one broken variant held at zero: the same integer
    wheel speeds, actuator targets, realised (v, ω) and mean m, bit for bit; wheel limits
    above the firmware's 1100 steps/s are capped as the commander caps them."""
    rng = np.random.default_rng(seed)
    B, N, S, h = 3, 4, 3, 0.005
    limit = rng.choice([600.0, 1000.0, 1500.0], B * N)
    twin, args = _commander_pair(B * N, limit, 20.0, 400.0, h)
    last = np.zeros((B * N, 2))
    broken = np.array([False, True, False])
    ctrl = np.zeros((S, B, 2 * N))
    applied, m_mean = np.zeros((B, N, 2)), np.zeros((B, N, 2))
    rad = 2 * np.pi / SPR
    saturated = limited = 0
    for _ in range(200):
        u = rng.normal(0.0, [0.15, 6.0], (B, N, 2))
        m = rng.normal(0.0, [0.02, 0.3], (S, B, N, 2))
        bad = physics_tick.wheel_targets(u, m, broken, *args, last, ctrl, applied, m_mean)
        assert bad == -1
        realised = np.zeros((B * N, 2))
        for j in range(S):
            target = np.where(broken.repeat(N)[:, None], 0.0, (u - m[j]).reshape(-1, 2))
            limited += int((np.abs(target - twin.last) > [0.1, 2.0]).any(axis=1).sum())
            left, right, sat = twin(target)
            saturated += int(sat.sum())
            v, w = wheels_to_unicycle(left, right, R, L, SPR)
            realised += np.column_stack([v, w])
            want = (np.column_stack([left, right]) * rad).reshape(B, -1)
            assert np.array_equal(ctrl[j], want)
        assert np.array_equal(last, twin.last)
        assert np.array_equal(m_mean, m.mean(axis=0))
        assert np.array_equal(applied, (realised / S).reshape(B, N, 2) + m.mean(axis=0))
    assert saturated > 200 and limited > 200  # both branches ran
    assert np.all(ctrl[:, 1] == 0.0)  # the broken variant's wheels stand still


def test_wheel_rounding_ties_go_to_even():
    """A wheel speed of exactly k + ½ steps/s rounds to the even neighbour, as numpy's rint:
    v = d·(k + ½) with ω = 0 (d = 2π r / 1000 m/step) for k = 0 … 40 (where d·(k + ½)/d
    is not exactly k + ½ both round the same inexact value)."""
    d = 2.0 * np.pi * R / SPR
    k = np.arange(41.0)
    n = len(k)
    twin, args = _commander_pair(n, np.full(n, 1000.0), 1e9, 1e9, 0.005)
    u = np.column_stack([d * (k + 0.5), np.zeros(n)])
    ctrl = np.zeros((1, n, 2))
    out = np.zeros((n, 1, 2))
    physics_tick.wheel_targets(
        u.reshape(n, 1, 2), np.zeros((1, n, 1, 2)), np.zeros(n, bool), *args,
        np.zeros((n, 2)), ctrl, out, out.copy(),
    )  # fmt: skip
    left, _, _ = twin(u)
    assert np.array_equal(ctrl[0, :, 0], left * (2 * np.pi / SPR))
    assert np.array_equal(left, np.rint(u[:, 0] / d))
    ties = u[:, 0] / d == k + 0.5
    assert ties.sum() > 30 and np.all(left[ties] % 2 == 0)


def test_a_non_finite_target_names_its_robot():
    twin, args = _commander_pair(4, np.full(4, 1000.0), 0.5, 3.0, 0.005)
    u = np.zeros((2, 2, 2))
    u[1, 0, 1] = np.nan
    bad = physics_tick.wheel_targets(
        u, np.zeros((1, 2, 2, 2)), np.zeros(2, bool), *args, np.zeros((4, 2)),
        np.zeros((1, 2, 4)), np.zeros((2, 2, 2)), np.zeros((2, 2, 2)),
    )  # fmt: skip
    assert bad == 2  # variant 1, robot 0
    s = load_scenario(None, ["formation.robots=2"])
    be = physics_backend(build_batch([s, s]))
    be.reset()
    with pytest.raises(RunError, match=r"robot\(s\) \[2\]"):
        be.step(u)


def test_headings_are_numpys_and_continue_past_a_half_turn():
    """Random unit quaternions (tilted bodies too): the kernel's heading is numpy's arctan2 of
    the same expression, bit for bit, the measurement the true pose plus the seed's draw times
    the variant's std, NaN for a broken variant and held when not sensing; a body turning by
    0.3 rad per call past ±π keeps a continuous heading (no 2π jump)."""
    rng = np.random.default_rng(5)
    B, N = 4, 3
    qadr = np.array([0, 9, 18], np.intp)
    qpos = np.zeros((B, 27))
    quat = rng.normal(size=(B, N, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    for n, a in enumerate(qadr):
        qpos[:, a : a + 3] = rng.normal(size=(B, 3))
        qpos[:, a + 3 : a + 7] = quat[:, n]
    true, last = np.zeros((B, N, 3)), np.zeros((B, N))
    broken = np.array([False, False, True, False])
    draws, std, meas = rng.normal(size=(2, N, 3)), rng.uniform(0, 0.01, (B, 3)), np.zeros((B, N, 3))
    seed_index = np.array([1, 0, 1, 1], np.intp)
    physics_tick.poses(qpos, qadr, True, last, broken, true, True, draws, seed_index, std, meas)
    want = _yaw(quat)
    assert np.array_equal(last, want)
    assert np.array_equal(true[~broken, :, 2], want[~broken])
    assert np.array_equal(true[~broken, :, 0], qpos[~broken][:, qadr])
    assert np.isnan(true[2]).all() and np.isnan(meas[2]).all()
    want_meas = true + draws[seed_index] * std[:, None, :]
    assert np.array_equal(meas[~broken], want_meas[~broken])
    physics_tick.poses(qpos, qadr, False, last, broken, true, False, draws, seed_index, std, meas)
    assert np.array_equal(meas[~broken], want_meas[~broken])  # held between measurements
    psi = []
    one = np.zeros((1, 7))
    for k in range(30):  # ψ = 2.5 + 0.3 k: past π at k = 3
        a = 2.5 + 0.3 * k
        one[0, 3:7] = np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)
        out, lst = np.zeros((1, 1, 3)), np.array([[psi[-1] if psi else 0.0]])
        physics_tick.poses(
            one, qadr[:1], not psi, lst, broken[:1], out, False, draws, seed_index, std, meas
        )
        psi.append(out[0, 0, 2])
    assert np.allclose(psi, 2.5 + 0.3 * np.arange(30), atol=1e-12)


class NumpyPeriod(PhysicsBackend):
    """The physics backend's period the numpy way: m(t) evaluated tick by tick, the robot
    backend's `WheelCommander` per substep, one ``mj_step`` call per variant and substep,
    headings from numpy, noise drawn tick by tick."""

    def reset(self):
        self.twin = WheelCommander(
            *self._wheels[:3], limit=self._wheels[3], accel_v=0.0, accel_omega=0.0, dt=1.0
        )
        self.twin.max_dv, self.twin.max_dw = self._wheels[4], self._wheels[5]
        self.k = 0
        self._rngs = [np.random.default_rng(int(s)) for s in self._seeds]
        self.broken = np.zeros(self.batch, bool)
        self._any_broken = False
        self._warnings = np.zeros(self.batch, np.int64)
        for b in range(self.batch):
            self._place(b)
        self.last_psi = None
        self.true = self._numpy_true()
        self.meas = self.true + self._numpy_noise()
        self.running = True
        return self._observe(None, None)

    def _numpy_noise(self):
        draws = np.stack([g.standard_normal((self.robots, 3)) for g in self._rngs])
        return draws[self.seed_index] * self.noise_std

    def _numpy_true(self):
        q = np.stack([d.qpos[self._qadr[:, None] + np.arange(7)] for d in self.data])
        psi = _yaw(q[..., 3:7])
        if self.last_psi is not None:
            last = self.last_psi
            step = (psi - last + np.pi) % (2 * np.pi) - np.pi
            psi = np.where(np.isfinite(last), last + step, psi)
        self.last_psi = psi
        pose = np.concatenate([q[..., :2], psi[..., None]], axis=-1)
        pose[self.broken] = np.nan
        return pose

    def step(self, u):
        u = np.asarray(u, float).reshape(self.batch * self.robots, 2)
        m = self.disturbance(self.k * self.dt + self._offsets).reshape(self.substeps, -1, 2)
        rad = 2 * np.pi / self._wheels[2]
        realised = np.zeros_like(u)
        for j in range(self.substeps):
            target = np.where(self.broken.repeat(self.robots)[:, None], 0.0, u - m[j])
            left, right, _ = self.twin(target)
            realised += np.column_stack(wheels_to_unicycle(left, right, *self._wheels[:3]))
            ctrl = (np.column_stack([left, right]) * rad[:, None]).reshape(self.batch, -1)
            for b, (model, d) in enumerate(zip(self.models, self.data, strict=True)):
                if not self.broken[b]:
                    d.ctrl[:] = ctrl[b]
                    self.mj.mj_step(model, d, self.per_substep)
        self._check()
        applied = realised / self.substeps + m.mean(axis=0)
        self.k += 1
        self.true = self._numpy_true()
        noise = self._numpy_noise()
        if self.k % self.sense_every == 0:
            self.meas = self.true + noise
            self.meas[self.broken] = np.nan
        shape = (self.batch, self.robots, 2)
        return self._observe(m.mean(axis=0).reshape(shape), applied.reshape(shape))


def _timeseries(backend_class, sets):
    s = load_scenario(ROOT / "formctl" / "scenarios" / "column3.yaml", sets)
    _, variants = variants_of(s)
    batch = build_batch(variants)
    be = backend_class(batch.scenarios, batch.initial, batch.disturbance, batch_seeds(batch))
    ticks = s.time.ticks
    done = run_loop(batch, be, recorder(batch, True), ticks)
    return done.timeseries(["adaptive", "baseline"]).select_dtypes("number").to_numpy()


def batch_seeds(batch):
    return np.array([s.seed for s in batch.scenarios])


@pytest.mark.parametrize(
    "sets",
    [
        ["time.duration=4", "time.settle=1"],
        # more substeps than two (3 disturbance intervals of 3.3 ms, 4 physics steps each),
        # measurements every third tick, the wheel commander's rate limit biting
        ["time.duration=3", "time.settle=1", "time.substeps=3", "physics.timestep=0.001",
         "sensing.rate=33.4", "drive.accel_v=0.2", "physics.slope=3"],
    ],
)  # fmt: skip
def test_a_closed_loop_run_is_the_numpy_periods_bit_for_bit(sets):
    """column3 (adaptive and baseline, noise and harmonic disturbances on) through the per-tick
    loop: every recorded column of every tick the same as the numpy period's."""
    fast = _timeseries(PhysicsBackend, sets)
    slow = _timeseries(NumpyPeriod, sets)
    assert fast.shape == slow.shape and fast.shape[0] > 0
    assert np.array_equal(fast, slow, equal_nan=True)


def test_a_variant_that_blows_up_is_broken_the_same_way(tmp_path, monkeypatch):
    """A force of 10²⁰ N on variant 1's first robot: MuJoCo flags the bad acceleration (and
    resets that variant's data). From that tick on its true and measured poses are NaN, its
    applied command zero and its bodies no longer stepped, while variant 0 drives on; every
    observation is the numpy period's, bit for bit. (MuJoCo logs the warning to
    MUJOCO_LOG.TXT in the working folder: a temporary one here.)"""
    monkeypatch.chdir(tmp_path)
    s = load_scenario(
        ROOT / "formctl" / "scenarios" / "column3.yaml", ["time.duration=1", "time.settle=0.5"]
    )
    pair = [s, s.model_copy(update={"seed": s.seed + 1})]
    runs = []
    for cls in (PhysicsBackend, NumpyPeriod):
        batch = build_batch(pair)
        be = cls(batch.scenarios, batch.initial, batch.disturbance, batch_seeds(batch))
        be.reset()
        u = np.broadcast_to([0.05, 0.1], (2, 3, 2))
        seen = [be.step(u)]
        be.data[1].qfrc_applied[0] = 1e20
        seen += [be.step(u) for _ in range(5)]
        time_1 = be.data[1].time
        seen += [be.step(u) for _ in range(5)]
        assert be.data[1].time == time_1  # not stepped once broken
        runs.append(seen)
    for fast, slow in zip(*runs, strict=True):
        for key in ("poses", "true_poses", "m", "applied"):
            assert np.array_equal(getattr(fast, key), getattr(slow, key), equal_nan=True), key
    last = runs[0][-1]
    assert np.isnan(last.true_poses[1]).all() and np.isnan(last.poses[1]).all()
    assert np.all(last.applied[1] == 0.0) and np.isfinite(last.true_poses[0]).all()
    assert np.isfinite(runs[0][0].true_poses).all()
