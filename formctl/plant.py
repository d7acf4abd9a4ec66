"""The plant beyond model (1), batched: the ``plant:`` section of B scenarios as the arrays of
the compiled `formctl.kernels.plant_tick`, and the stability bound of a scenario (`mu_bound`).

What each term does, in the order a command meets them (the kernel's docstring has the
equations): the link delays it by ``command_delay``; the robot turns it into wheel speeds,
rounded to ``wheel_quantum`` steps/s, with ``wheel_noise``; the motors follow with a first-order
lag ``actuator_tau``; the wheels and the body channels lose efficiency k(t); model (1) moves the
robot with m(t), plus a lateral ``slip`` velocity that model (1) cannot represent; the camera
takes frames at ``sensing.rate`` and delivers them ``pose_delay`` later. Delays are whole
control ticks (rounded), each variant its own: a sweep of delays is one batch.

The ideal plant (the defaults) is not simulated here at all: ``active`` is false and the loops
integrate model (1) as before, bit for bit.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl import kernels
from formctl.disturbance import Disturbance
from formctl.loop.distinct import fleets, per_distinct, robot_rows
from formctl.scenario import ChannelDisturbance, FormationConfig, Scenario
from formctl.stability import Loop, Noise, integral_bound, noise_bound, stability_bound

Array = NDArray[Any]  # float arrays; shapes are in the docstrings

_NONE = ChannelDisturbance()


@dataclass
class Plant:
    """B variants' plants for N robots.

    active: any variant's plant is not ideal; cmd_delay, pose_delay (B,) [ticks]; tau (B,) [s];
    quantum, wheel_noise (B,) [steps/s]; mps, half_axle (B, N) [m/step, m]; efficiency_body
    (k_v, k_ω) and efficiency_wheels (k_l, k_r): `Disturbance` signals (their bias 1 = no
    loss); slip: a `Disturbance` whose channel 0 is the lateral velocity [m/s]; seeds (B,) of
    the wheel noise (a stream of its own, so that turning it on leaves the pose noise alone).
    """

    active: bool
    cmd_delay: NDArray[np.intp]
    pose_delay: NDArray[np.intp]
    tau: Array
    quantum: Array
    wheel_noise: Array
    mps: Array
    half_axle: Array
    efficiency_body: Disturbance
    efficiency_wheels: Disturbance
    slip: Disturbance
    seeds: Array

    @classmethod
    def ideal(cls, batch: int, robots: int) -> Plant:
        """Model (1) exactly, for B variants of N e-puck2s."""
        s = Scenario(formation=FormationConfig(robots=robots))
        return cls.build([s] * batch, robots)

    @classmethod
    def build(cls, scenarios: list[Scenario], robots: int) -> Plant:
        """The plant of each scenario (B of them) for N = ``robots`` robots; the rows of the
        scenarios that share a plant section, or a fleet of robots, are made once."""
        dt = scenarios[0].time.dt
        plants = [s.plant for s in scenarios]
        ticks = np.array(per_distinct(plants, id, lambda p: p.delay_ticks(dt)), np.intp)
        ticks = ticks.reshape(-1, 2)
        fleet = fleets(scenarios, robots)

        def per_robot(attr: str) -> Array:
            return np.array(robot_rows(fleet, attr))

        effs = per_distinct(plants, id, lambda p: [p.efficiency_for(i) for i in range(robots)])
        slips = per_distinct(plants, id, lambda p: [(p.slip_for(i), _NONE) for i in range(robots)])
        return cls(
            active=not all(per_distinct(plants, id, lambda p: p.ideal())),
            cmd_delay=np.ascontiguousarray(ticks[:, 0]),
            pose_delay=np.ascontiguousarray(ticks[:, 1]),
            tau=np.array([s.plant.actuator_tau for s in scenarios], float),
            quantum=np.array([s.plant.wheel_quantum for s in scenarios], float),
            wheel_noise=np.array([s.plant.wheel_noise for s in scenarios], float),
            mps=2.0 * np.pi * per_robot("wheel_radius") / per_robot("steps_per_rev"),
            half_axle=per_robot("axle") / 2.0,
            efficiency_body=Disturbance.from_channels(
                per_distinct(effs, id, lambda r: [(e.v, e.omega) for e in r])
            ),
            efficiency_wheels=Disturbance.from_channels(
                per_distinct(effs, id, lambda r: [(e.left, e.right) for e in r])
            ),
            slip=Disturbance.from_channels(slips),
            seeds=np.array([s.seed for s in scenarios]),
        )


class PlantRun:
    """The plant's state during one simulation, and its signals block by block (the simulator
    `formctl.backends.sim.SimBackend` owns one).

    ring (R_c, B, N, 2): commands sent; frames (R_p, B, N, 3): camera frames; wheel (B, N, 2)
    [steps/s]: the wheels' actual speeds (zero at rest); block signals (T, S, U, N).
    """

    def __init__(self, plant: Plant, dt: float, substeps: int, seed_index: Array, seeds: Array):
        self.p = plant
        self.dt = dt
        self.h = dt / substeps
        self.offsets = (np.arange(substeps) + 0.5) * self.h
        b, n = plant.mps.shape
        self.shape = (b, n)
        tau = plant.tau
        with np.errstate(divide="ignore", invalid="ignore"):
            self.decay = np.where(tau > 0, np.exp(-self.h / np.where(tau > 0, tau, 1.0)), 0.0)
            self.beta = np.where(tau > 0, tau / self.h * (1.0 - self.decay), 0.0)
        self.seed_index = seed_index
        self._wseeds = seeds
        self.ring = np.zeros((int(plant.cmd_delay.max(initial=0)) + 1, b, n, 2))
        self.frames = np.zeros((int(plant.pose_delay.max(initial=0)) + 1, b, n, 3))
        self.wheel = np.zeros((b, n, 2))
        self.block_start = 0

    def reset(self, meas: Array) -> None:
        """Back to rest: no command sent, wheels still, every frame the first one (B, N, 3)."""
        self.ring[...] = 0.0
        self.wheel[...] = 0.0
        self.frames[...] = meas
        self._rngs = [np.random.default_rng([int(s), 11]) for s in self._wseeds]

    def fill(self, k: int, ticks: int) -> None:
        """The signals of ticks k … k + ticks − 1 at the substep midpoints."""
        self.block_start = k
        t0 = k * self.dt
        p = self.p
        if not p.active:
            one = np.ones((1, 1, 1, 1))
            self.ev = self.ew = self.el = self.er = one
            self.slip = np.zeros((1, 1, 1, 1))
            self.wnoise = np.zeros((1, 1, 1, 2))
            return
        self.ev, self.ew = p.efficiency_body.block(t0, self.dt, self.offsets, ticks)
        self.el, self.er = p.efficiency_wheels.block(t0, self.dt, self.offsets, ticks)
        self.slip, _ = p.slip.block(t0, self.dt, self.offsets, ticks)
        n = self.shape[1]
        if p.wheel_noise.any():
            draws = [g.standard_normal((ticks, n, 2)) for g in self._rngs]
            self.wnoise = np.stack(draws, axis=1)
        else:
            self.wnoise = np.zeros((1, 1, 1, 2))

    def view(self, k: int) -> kernels.PlantArrays:
        """The arrays of `kernels.plant_tick` from tick k of the current block on."""
        j = k - self.block_start if self.p.active else 0
        p = self.p

        def cut(a: Array) -> Array:
            return a[j:] if self.p.active else a

        return kernels.PlantArrays(
            p.active, p.cmd_delay, p.pose_delay, self.decay, self.beta, p.quantum,
            p.wheel_noise, p.mps, p.half_axle, self.ring, self.frames, self.wheel,
            cut(self.ev), cut(self.ew), cut(self.el), cut(self.er), p.efficiency_body.index,
            cut(self.slip), p.slip.index, cut(self.wnoise) if p.wheel_noise.any() else self.wnoise,
        )  # fmt: skip


def mu_bound(s: Scenario) -> float:
    """Smallest μ [s] at which scenario ``s``'s fast contour works (`formctl.stability`): the
    root-locus edge for its dt and differentiator, the plant's command and pose delays in
    ticks, its motor lag and the outer loop through F in each channel (`outer_gains`; with
    ``controller.predict`` the delays and the coupling leave the loop: a predictor that
    assumes the plant's delays, ``controller.predict_delay`` unset or equal to them, the
    mismatch of one that does not is not modelled), raised to where its noise keeps |Θ|
    inside ``controller.theta_limit`` (`noise_of`)."""
    c = s.controller
    dc, dp = s.plant.delay_ticks(s.time.dt)
    if c.predict:
        dc = dp = 0
    d = c.differentiator
    lag = s.plant.actuator_tau
    return _mu_bound(s.time.dt, d.kind, d.tau, dc, dp, lag, outer_gains(s), noise_of(s))


def ki_bound(s: Scenario) -> float:
    """Largest ``controller.ki`` [1/s²] at which scenario ``s``'s integral law is stable
    (`formctl.stability.integral_bound` (25)–(26)): its dt, the plant's command and pose delays
    in ticks (none with ``controller.predict``, whose law acts on the pose carried over them),
    its motor lag, A_xx (the larger of A_xx, A_yy) forward, A_ψψ for the heading, steered by
    A_yy with ``controller.feedforward``."""
    c = s.controller
    dc, dp = (0, 0) if c.predict else s.plant.delay_ticks(s.time.dt)
    A = c.A_matrix()
    along = max(A[0][0], A[1][1], 0.0)
    return integral_bound(
        s.time.dt,
        dc + dp,
        s.plant.actuator_tau,
        along,
        max(A[2][2], 0.0),
        along if c.feedforward else 0.0,
    )


def outer_gains(s: Scenario) -> tuple[float, float]:
    """Each channel's gain in F [1/s] (`formctl.stability` (17)): forward max(A_xx, A_yy),
    heading A_ψψ plus, with ``controller.feedforward``, max(A_xx, A_yy) (the heading-rate
    feed-forward's feedback of the measured heading); (0, 0) with ``controller.predict``,
    whose tuning law does not see F."""
    c = s.controller
    if c.predict:
        return (0.0, 0.0)
    A = c.A_matrix()
    lateral = max(A[0][0], A[1][1], 0.0)
    return (lateral, max(A[2][2] + (lateral if c.feedforward else 0.0), 0.0))


def loops_of(s: Scenario) -> tuple[Loop, Loop]:
    """Scenario ``s``'s fast contour, forward and heading channel (`formctl.stability.Loop`)."""
    c = s.controller
    dc, dp = (0, 0) if c.predict else s.plant.delay_ticks(s.time.dt)
    d = c.differentiator
    lag = s.plant.actuator_tau
    v, w = outer_gains(s)
    return _loops(s.time.dt, d.kind, d.tau, dc, dp, lag, (v, w))


@functools.lru_cache(maxsize=4096)
def _loops(
    dt: float, kind: str, tau: float, dc: int, dp: int, lag: float, outer: tuple[float, float]
) -> tuple[Loop, Loop]:
    v, w = (Loop.of(dt, kind, tau, command=dc, pose=dp, lag=lag, outer=o) for o in outer)
    return v, w


@functools.lru_cache(maxsize=4096)
def _mu_bound(
    dt: float,
    kind: str,
    tau: float,
    dc: int,
    dp: int,
    lag: float,
    outer: tuple[float, float],
    noise: Noise,
) -> float:
    """`mu_bound` of what it depends on (about 10 ms each): kept for the scenarios that share
    them, e.g. every point of an edge search along an axis the bound does not see."""
    edge = stability_bound(dt, kind, tau, delay=dc + dp, lag=lag, outer=outer)
    return noise_bound(edge, dt, _loops(dt, kind, tau, dc, dp, lag, outer), noise)


def noise_of(s: Scenario) -> Noise:
    """What drives scenario ``s``'s Θ − m besides m: the camera's pose noise (held between
    frames), the wheels' noise and their rounding to ``wheel_quantum`` (uniform: std q/√12)
    as body velocities of the robot where they are largest, the peak |m| (eq. 2, scale
    applied), ``theta_limit`` and the run's robot-ticks."""
    n = s.formation.robots
    p = s.plant
    wheel = math.sqrt(p.wheel_noise**2 + p.wheel_quantum**2 / 12.0)  # [steps/s] per wheel
    v = w = 0.0
    for i in range(n):
        r = s.robot(i)
        mps = 2.0 * math.pi * r.wheel_radius / r.steps_per_rev
        v = max(v, mps * wheel / math.sqrt(2.0))  # (l + r)/2 of two independent wheels
        w = max(w, mps * wheel / (math.sqrt(2.0) * r.axle / 2.0))  # (r − l)/(2·L/2)
    bounds = s.disturbance.bounds(n)
    rate = s.sensing.rate
    hold = 1 if rate is None else max(int(round(1.0 / (rate * s.time.dt))), 1)
    return Noise(
        pose=(s.sensing.noise_xy, s.sensing.noise_psi),
        velocity=(v, w),
        hold=hold,
        m_max=(max(b["m_v_max"] for b in bounds), max(b["m_omega_max"] for b in bounds)),
        limit=(float(s.controller.theta_limit[0]), float(s.controller.theta_limit[1])),
        samples=s.time.ticks * n,
    )


class RobotPlant:
    """One emulated robot's plant (`formctl.backends.epuck.firmware.EmulatedRobot`): the terms
    of `kernels.plant_tick` in the emulator's continuous time, so that ``formctl drive``
    against ``formctl emulate`` is the experiment ``formctl run`` simulates at the drive's rate.

    A wheel command [steps/s] (already whole steps: the protocol carries integers; rounded to
    ``wheel_quantum`` beyond 1) takes effect ``command_delay`` s after it arrives, with one
    wheel-noise draw held until the next command (the simulator draws one per tick); the wheels
    follow with the first-order lag, exact per substep; efficiency k(t) and slip are the same
    signals, on the emulator's clock (its t = 0 is the first motion command). The camera delay
    is the emulated tracker's (`formctl.backends.epuck.emulator.TrackerConfig.delay`).
    """

    def __init__(self, s: Scenario, index: int, seed: int = 0):
        n = s.formation.robots
        self.p = s.plant
        self.i = index
        plant = Plant.build([s], n)
        self._body, self._wheels, self._slip = (
            plant.efficiency_body,
            plant.efficiency_wheels,
            plant.slip,
        )
        self._rng = np.random.default_rng([seed, index, 11])
        self._pending: list[tuple[float, float, float, float, float]] = []
        self.command_now = (0.0, 0.0, 0.0, 0.0)
        self.wheel = [0.0, 0.0]

    def command(self, left: float, right: float, now: float) -> None:
        """A wheel command [steps/s] received at ``now`` [s]."""
        q, sd = self.p.wheel_quantum, self.p.wheel_noise
        if q > 1:
            left, right = q * round(left / q), q * round(right / q)
        nl, nr = self._rng.normal(0.0, sd, 2) if sd > 0 else (0.0, 0.0)
        self._pending.append((now + self.p.command_delay, left, right, nl, nr))

    def step(self, now: float, t: float, h: float) -> tuple[float, float, float, float, float]:
        """Advance the wheels over [now, now + h] [s]: (left, right) mean speeds [steps/s]
        after the lag and the wheel efficiency, (k_v, k_ω), lateral slip [m/s], at signal time
        t [s] (the substep's midpoint on the emulator's clock)."""
        while self._pending and self._pending[0][0] <= now:
            self.command_now = self._pending.pop(0)[1:]
        tau = self.p.actuator_tau
        out = []
        for w in (0, 1):
            c = self.command_now[w]
            if tau > 0:
                dec = math.exp(-h / tau)
                out.append(c + (self.wheel[w] - c) * tau / h * (1 - dec) + self.command_now[2 + w])
                self.wheel[w] = c + (self.wheel[w] - c) * dec
            else:
                out.append(c + self.command_now[2 + w])
                self.wheel[w] = c
        tt = np.asarray(t)
        kl, kr = self._wheels(tt)[0, self.i]
        kv, kw = self._body(tt)[0, self.i]
        lat = float(self._slip(tt)[0, self.i, 0])
        return out[0] * float(kl), out[1] * float(kr), float(kv), float(kw), lat
