"""The plant a recording was made on: command delay, motor lag and efficiency from the
commands and the poses (``formctl identify``).

For robot i and control tick k the recording holds the pose p_k = (x, y, ψ) at t_k and the
command u_k = (v, ω) the controller sent at t_k. The body velocity over tick k is measured from
two successive poses, exactly for the arc of model (1) with the velocities held:

    ω̂_k = wrap(ψ_{k+1} − ψ_k)/dt,   v̂_k = chord_k / (dt · sinc(ω̂_k dt/2)),

chord_k the displacement along the mid-tick heading. The plant of `formctl.plant` predicts it,
per channel c ∈ {v, ω},

    ŷ_k = K_c · z_k(τ_c, d) − m_k,

z_k the mean over tick k of the command delayed by d whole ticks (zero before the first
arrives) through the first-order lag τ_c from rest, exactly (zero-order hold):
w_{k+1} = a·w_k + (1 − a)·c_k, z_k = (1 − β)·c_k + β·w_k, a = e^{−dt/τ}, β = (τ/dt)(1 − a),
c_k = u_{k−d}. K_c is the channel's efficiency; m_k the recording's disturbance where it is
known (a simulated run), else an unknown constant (a bias b_c = −m̄_c fitted beside K_c).

The fit: for every τ on a grid and every d the pair (K_c, b_c) is linear least squares; d
minimises the channels' summed 1 − R²; τ_c is refined between its grid neighbours. Each
estimate's 95 % interval comes from a moving-block bootstrap over ticks (blocks of 1 s, the
same blocks for every robot and channel). A parameter the recording does not excite —
a channel whose command is nearly constant, a delay or lag whose change moves the prediction
by less than `EXCITATION` of the signal (the lag: in either channel) — is refused with the
reason (`NotExcitedError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar
from scipy.signal import lfilter

from formctl.errors import InputError
from formctl.kinematics import arc_step

Array = NDArray[Any]  # float arrays; shapes are in the docstrings

CHANNELS = ("v", "omega")

#: Smallest RMS change of the predicted velocity, relative to its RMS, that one tick more
#: delay or a 50 % longer lag must make for the recording to say anything of them: a floor
#: (constant commands make 0), not a test; the intervals say how well each is known.
EXCITATION = 0.01
#: Smallest RMS of a channel's command changes for its efficiency to be identified
#: [m/s, rad/s]: a tenth of a wheel step per tick.
MIN_COMMAND = (1e-3, 1e-2)
#: The lag grid [s]: 0 and 161 values from 1 ms to 2 s (4 % apart).
TAU_GRID = np.concatenate([[0.0], np.geomspace(1e-3, 2.0, 161)])


class NotExcitedError(InputError):
    """The recording does not excite a parameter: one line naming it and why."""


@dataclass(frozen=True)
class Recording:
    """N robots' recording at a fixed control period.

    dt [s]; pose (N, T, 3) [m, m, rad]; u (N, T, 2) commands [m/s, rad/s]; m (N, T, 2) the
    disturbance [m/s, rad/s], or None where it is unknown; substeps: of the simulator."""

    dt: float
    pose: Array
    u: Array
    m: Array | None
    substeps: int = 1

    def velocities(self) -> Array:
        """The body velocities (N, T − 1, 2) [m/s, rad/s] over each tick, from the poses."""
        x, y, psi = (self.pose[..., i] for i in range(3))
        dpsi = np.angle(np.exp(1j * np.diff(psi, axis=1)))
        mid = psi[:, :-1] + dpsi / 2.0
        chord = np.diff(x, axis=1) * np.cos(mid) + np.diff(y, axis=1) * np.sin(mid)
        return np.stack([chord / np.sinc(dpsi / (2.0 * np.pi)), dpsi], axis=-1) / self.dt


def read_run(folder: Path, variant: str = "adaptive") -> Recording:
    """The recording of ``variant`` in a formctl results folder (``timeseries.csv``; dt and
    substeps from its ``scenario.yaml`` where it has one, else from the time column). Its m(t)
    is known in a simulated run; in a drive of real robots (``summary.json`` ``backend:
    robots``) it is not, whatever the m columns hold."""
    import pandas as pd
    import yaml

    csv = folder / "timeseries.csv"
    if not csv.is_file():
        raise InputError(f"{folder}: no timeseries.csv (not a formctl run or drive folder)")
    try:
        ts = pd.read_csv(csv)
    except (OSError, ValueError) as exc:
        raise InputError(f"{csv}: unreadable: {exc}") from None
    need = {"t", "robot", "x", "y", "psi", "v", "omega"}
    if missing := sorted(need - set(ts.columns)):
        raise InputError(f"{csv}: missing column(s) {', '.join(missing)}")
    if "variant" in ts.columns:
        names = list(dict.fromkeys(ts["variant"].astype(str)))
        if variant not in names:
            raise InputError(f"{csv}: no variant {variant!r} (it holds {', '.join(names)})")
        ts = ts[ts["variant"].astype(str) == variant]
    if ts.empty:
        raise InputError(f"{csv}: no rows" + (f" of variant {variant!r}" if variant else ""))
    robots = sorted(ts["robot"].unique())
    frames = [ts[ts["robot"] == r].sort_values("t") for r in robots]
    try:
        t = frames[0]["t"].to_numpy(float)
    except (TypeError, ValueError):
        raise InputError(f"{csv}: t: not numbers on every row") from None
    if len(t) < 50 or any(len(f) != len(t) for f in frames):
        raise InputError(f"{csv}: needs ≥ 50 ticks per robot, every robot on the same ticks")
    substeps = 1
    dt = float(np.median(np.diff(t)))
    spec = folder / "scenario.yaml"
    if spec.is_file():
        try:
            time = (yaml.safe_load(spec.read_text()) or {}).get("time", {})
            scenario_dt = float(time.get("dt", dt))
            substeps = int(time.get("substeps", 1))
        except (yaml.YAMLError, AttributeError, TypeError, ValueError):
            raise InputError(f"{spec}: unreadable time section") from None
        if not abs(dt - scenario_dt) <= 0.1 * scenario_dt:
            raise InputError(
                f"{csv}: its ticks are {dt:g} s apart, the scenario's dt is {scenario_dt:g} s"
            )
        dt = scenario_dt
    if not dt > 0:
        raise InputError(f"{csv}: t does not advance")

    def cols(*names: str) -> Array:
        try:
            return np.stack([f[list(names)].to_numpy(float) for f in frames])
        except (TypeError, ValueError):
            raise InputError(f"{csv}: {', '.join(names)}: not numbers on every row") from None

    pose, u = cols("x", "y", "psi"), cols("v", "omega")
    m = cols("m_v", "m_omega") if {"m_v", "m_omega"} <= set(ts.columns) else None
    if m is not None and (not np.isfinite(m).all() or _robots(folder)):
        m = None
    if not (np.isfinite(pose).all() and np.isfinite(u).all()):
        raise InputError(
            f"{csv}: poses and commands must be finite on every tick (a drive's stale truth "
            "poses are empty)"
        )
    return Recording(dt=dt, pose=pose, u=u, m=m, substeps=max(substeps, 1))


def _robots(folder: Path) -> bool:
    """Whether ``folder`` is a `formctl drive` of real robots (its m(t) is not known)."""
    import json

    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and summary.get("backend") == "robots"


def lagged(c: Array, tau: float, dt: float) -> Array:
    """The mean over each tick of the lag τ [s]'s output from rest, input c (..., T) held per
    tick (exact for a first-order lag; τ = 0: c itself)."""
    if tau <= 0.0:
        return c
    a = math.exp(-dt / tau)
    beta = tau / dt * (1.0 - a)
    w = lfilter([0.0, 1.0 - a], [1.0, -a], c, axis=-1)
    return (1.0 - beta) * c + beta * w


def delayed(z: Array, d: int) -> Array:
    """z (..., T) d ticks later, zero before."""
    if d == 0:
        return z
    out = np.zeros_like(z)
    out[..., d:] = z[..., :-d]
    return out


@dataclass
class Estimate:
    """A parameter's value with its 95 % bootstrap interval [low, high]."""

    value: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "low": self.low, "high": self.high}


@dataclass
class ChannelFit:
    """One channel's fit: lag τ [s], efficiency K, bias m̄ (None where m was known), the
    fit's R² and residual RMS [m/s or rad/s]."""

    tau: Estimate
    efficiency: Estimate
    bias: Estimate | None
    r2: float
    rms: float


@dataclass
class Identified:
    """The plant of a recording: command delay (ticks and seconds), per channel fits."""

    dt: float
    delay_ticks: Estimate
    channels: dict[str, ChannelFit]
    ticks: int
    robots: int
    known_m: bool
    excitation: dict[str, float] = field(default_factory=dict)

    @property
    def tau(self) -> float:
        """One actuator_tau for the plant: the channels' lags weighted by their intervals'
        inverse squared widths (the plant has one lag for both wheels)."""
        vals, wts = [], []
        for c in self.channels.values():
            width = max(c.tau.high - c.tau.low, 1e-6)
            vals.append(c.tau.value)
            wts.append(1.0 / width**2)
        return float(np.average(vals, weights=wts))

    def plant(self) -> dict[str, Any]:
        """The ``plant:`` section these estimates mean (body-channel efficiency)."""
        eff = {c: {"bias": round(f.efficiency.value, 4)} for c, f in self.channels.items()}
        return {
            "command_delay": round(self.delay_ticks.value * self.dt, 6),
            "actuator_tau": round(self.tau, 5),
            "efficiency": [eff],
        }

    def as_dict(self) -> dict[str, Any]:
        return {
            "dt": self.dt,
            "ticks": self.ticks,
            "robots": self.robots,
            "disturbance": "known (subtracted)" if self.known_m else "unknown (bias fitted)",
            "command_delay_ticks": self.delay_ticks.as_dict(),
            "command_delay_s": {k: v * self.dt for k, v in self.delay_ticks.as_dict().items()},
            "channels": {
                c: {
                    "actuator_tau": f.tau.as_dict(),
                    "efficiency": f.efficiency.as_dict(),
                    "bias": None if f.bias is None else f.bias.as_dict(),
                    "r2": f.r2,
                    "rms": f.rms,
                }
                for c, f in self.channels.items()
            },
            "excitation": self.excitation,
            "plant": self.plant(),
        }


def smoothed(a: Array, ticks: int) -> Array:
    """The causal mean of a (..., T) over ``ticks`` ticks (zero before the recording: the
    robots stand before it starts). Linear and time-invariant, so it commutes with the delay
    and the lag, and the model holds between the smoothed velocity and smoothed prediction."""
    if ticks <= 1:
        return a
    return lfilter(np.full(ticks, 1.0 / ticks), [1.0], a, axis=-1)


class _Channel:
    """One channel's data: y (N, T−1) the velocity plus the known m, u (N, T−1) its command,
    z (G, N, T−1) the lag grid's outputs, each smoothed over ``box`` ticks."""

    def __init__(self, y: Array, u: Array, dt: float, bias: bool, box: int = 1):
        self.u, self.dt, self.bias, self.box = u, dt, bias, box
        self.y = smoothed(y, box)
        self.z = np.stack([self.pred(tau) for tau in TAU_GRID])

    def pred(self, tau: float) -> Array:
        """The command (N, T−1) through the lag τ [s], smoothed like y."""
        return smoothed(lagged(self.u, tau, self.dt), self.box)

    def sse(self, z: Array, w: Array) -> tuple[Array, Array, Array]:
        """SSE, K, b of y ≈ K z + b (b = 0 without bias) for z (G, N, T') with tick weights
        w (T',), for every grid row at once."""
        y = self.y[:, -z.shape[-1] :] if z.shape[-1] != self.y.shape[-1] else self.y
        sw = w.sum() * y.shape[0]
        szz = np.einsum("gnt,gnt,t->g", z, z, w)
        szy = np.einsum("gnt,nt,t->g", z, y, w)
        syy = float(np.einsum("nt,nt,t->", y, y, w))
        if self.bias:
            sz = np.einsum("gnt,t->g", z, w)
            sy = float(np.einsum("nt,t->", y, w))
            det = szz * sw - sz * sz
            with np.errstate(divide="ignore", invalid="ignore"):
                K = np.where(det > 0, (szy * sw - sz * sy) / det, 0.0)
                b = np.where(det > 0, (szz * sy - sz * szy) / det, 0.0)
            sse = syy - K * szy - b * sy
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                K = np.where(szz > 0, szy / szz, 0.0)
            b = np.zeros_like(K)
            sse = syy - K * szy
        return np.maximum(sse, 0.0), K, b

    def at(self, d: int, w: Array, rows: Array | None = None) -> tuple[Array, Array, Array]:
        """`sse` with the command delayed d ticks (the first d ticks left out: they see the
        recording's start, not the command)."""
        z = self.z if rows is None else self.z[rows]
        zd = delayed(z, d)[..., d:]
        return self.sse(zd, w[d:])

    def tss(self, w: Array) -> float:
        y = self.y
        mean = float(np.einsum("nt,t->", y, w)) / (w.sum() * y.shape[0])
        return float(np.einsum("nt,t->", (y - mean) ** 2, w))


def _refine(ch: _Channel, d: int, w: Array, g: int) -> float:
    """τ [s] minimising the SSE between grid points g − 1 and g + 1."""
    lo = TAU_GRID[max(g - 1, 0)]
    hi = TAU_GRID[min(g + 1, len(TAU_GRID) - 1)]
    if hi <= lo:
        return float(TAU_GRID[g])

    def cost(tau: float) -> float:
        z = delayed(ch.pred(tau)[None], d)[..., d:]
        return float(ch.sse(z, w[d:])[0][0])

    best = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-5})
    tau = float(best.x)
    return tau if cost(tau) <= cost(float(TAU_GRID[g])) else float(TAU_GRID[g])


def identify(
    rec: Recording,
    *,
    max_delay: float = 0.5,
    resamples: int = 200,
    seed: int = 0,
    smooth: float = 0.0,
) -> Identified:
    """The plant of recording ``rec``: command delay up to ``max_delay`` [s], each channel's lag
    and efficiency (and bias where m is unknown), each with its 95 % interval from
    ``resamples`` block-bootstrap draws (seeded: the same recording gives the same numbers).
    ``smooth`` [s]: fit the velocities and predictions averaged over that long (`smoothed`),
    for a pose stream that repeats or skips frames against the control ticks.
    NotExcitedError where the recording does not excite a parameter."""
    dt = rec.dt
    box = max(int(round(smooth / dt)), 1)
    meas = rec.velocities()  # (N, T−1, 2)
    ticks = meas.shape[1]
    m = None if rec.m is None else 0.5 * (rec.m[:, :-1] + rec.m[:, 1:])
    bias = m is None
    chans: dict[str, _Channel] = {}
    for j, name in enumerate(CHANNELS):
        u = rec.u[:, :-1, j]
        spread = float(np.sqrt(np.mean((u - u.mean()) ** 2)))
        level = float(np.sqrt(np.mean(u**2)))
        if (spread if bias else level) < MIN_COMMAND[j]:
            raise NotExcitedError(
                f"the recording does not excite the {name} channel: its command varies by "
                f"{spread:.2g} RMS (needs ≥ {MIN_COMMAND[j]:g}); its efficiency is unknown"
            )
        y = meas[..., j] + (0.0 if m is None else m[..., j])
        chans[name] = _Channel(y, u, dt, bias, box)
    D = max(0, min(int(round(max_delay / dt)), ticks // 4))
    ones = np.ones(ticks)

    def best_delay(w: Array, candidates: range) -> tuple[int, dict[str, int]]:
        costs, grids = [], []
        for d in candidates:
            total, g = 0.0, {}
            for name, ch in chans.items():
                sse, _, _ = ch.at(d, w)
                g[name] = int(np.argmin(sse))
                total += float(sse[g[name]]) / max(ch.tss(w), 1e-300)
            costs.append(total)
            grids.append(g)
        i = int(np.argmin(costs))
        return candidates[i], grids[i]

    d, grid = best_delay(ones, range(D + 1))
    fits: dict[str, tuple[float, float, float, float, float]] = {}
    for name, ch in chans.items():
        tau = _refine(ch, d, ones, grid[name])
        z = delayed(ch.pred(tau)[None], d)[..., d:]
        sse, K, b = ch.sse(z, ones[d:])
        y = ch.y[:, d:]
        tss = float(((y - y.mean()) ** 2).sum())
        fits[name] = (tau, float(K[0]), float(b[0]), 1.0 - float(sse[0]) / tss,
                      math.sqrt(float(sse[0]) / y.size))  # fmt: skip

    excitation = _excitation(chans, d, fits, dt)
    # One lag drives both wheels: a recording that excites it in one channel identifies it
    # (`Identified.tau` weights the channels by their intervals).
    judged = {
        "motor lag": max(excitation[f"{c} lag"] for c in chans),
        "command delay": excitation["command delay"],
    }
    for what, ratio in judged.items():
        if ratio < EXCITATION:
            raise NotExcitedError(
                f"the recording does not excite the {what}: changing it moves the predicted "
                f"velocity by {100 * ratio:.2g} % RMS (needs ≥ {100 * EXCITATION:g} %); "
                "drive a trajectory with steps in v and ω (formctl drive excite3)"
            )

    # Moving-block bootstrap: weights = how often each tick is drawn; each channel's lag on a
    # fine window around its estimate, the delay among its neighbours.
    rng = np.random.default_rng(seed)
    block = max(int(round(1.0 / dt)), 1)
    starts = max(ticks - block + 1, 1)
    nblocks = math.ceil(ticks / block)
    near = list(range(max(d - 1, 0), min(d + 1, D) + 1))
    boot = {name: _Window(ch, fits[name][0], near, near[-1]) for name, ch in chans.items()}
    draws: dict[str, list[tuple[float, float, float]]] = {c: [] for c in chans}
    delays = []
    for _ in range(resamples):
        w = np.zeros(ticks)
        for s in rng.integers(0, starts, nblocks):
            w[s : s + block] += 1.0
        costs = [sum(boot[c].cost(i, w) for c in chans) for i in range(len(near))]
        i = int(np.argmin(costs))
        delays.append(near[i])
        for name in chans:
            draws[name].append(boot[name].fit(i, w))

    def interval(value: float, xs: list[float]) -> Estimate:
        lo, hi = np.percentile(xs, [2.5, 97.5])
        return Estimate(value, float(min(lo, value)), float(max(hi, value)))

    channels = {}
    for name, (tau_c, k_c, b_c, r2, rms) in fits.items():
        arr = np.array(draws[name])
        channels[name] = ChannelFit(
            tau=interval(tau_c, list(arr[:, 0])),
            efficiency=interval(k_c, list(arr[:, 1])),
            bias=interval(-b_c, list(-arr[:, 2])) if bias else None,
            r2=r2,
            rms=rms,
        )
    return Identified(
        dt=dt,
        delay_ticks=interval(float(d), [float(x) for x in delays]),
        channels=channels,
        ticks=ticks,
        robots=meas.shape[0],
        known_m=not bias,
        excitation=excitation,
    )


class _Window:
    """A channel's sums for the bootstrap: the lag on 41 values around τ̂ [s] (±50 %; 0 … dt
    when τ̂ = 0), each delay of ``near``, summed over robots per tick from tick ``skip`` on, so
    that a resample's weighted least squares is a product with its tick weights."""

    def __init__(self, ch: _Channel, tau: float, near: list[int], skip: int):
        self.taus = tau * np.linspace(0.5, 1.5, 41) if tau > 0 else np.linspace(0.0, ch.dt, 41)
        self.bias, self.skip = ch.bias, skip
        z = np.stack([ch.pred(t) for t in self.taus])  # (G, N, T)
        y = ch.y[:, skip:]
        self.sy = y.sum(axis=0)
        self.syy = (y * y).sum(axis=0)
        self.n = float(y.shape[0])
        self.zz, self.zy, self.z = [], [], []
        for d in near:
            zd = delayed(z, d)[..., skip:]
            self.zz.append((zd * zd).sum(axis=1))
            self.zy.append((zd * y).sum(axis=1))
            self.z.append(zd.sum(axis=1))

    def _solve(self, i: int, w: Array) -> tuple[Array, Array, Array]:
        w = w[self.skip :]
        szz, szy, sz = self.zz[i] @ w, self.zy[i] @ w, self.z[i] @ w
        sy, syy, sw = float(self.sy @ w), float(self.syy @ w), self.n * float(w.sum())
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.bias:
                det = szz * sw - sz * sz
                K = np.where(det > 0, (szy * sw - sz * sy) / det, 0.0)
                b = np.where(det > 0, (szz * sy - sz * szy) / det, 0.0)
            else:
                K = np.where(szz > 0, szy / szz, 0.0)
                b = np.zeros_like(K)
        sse = np.maximum(syy - K * szy - b * sy, 0.0)
        tss = max(syy - sy * sy / sw, 1e-300)
        return sse / tss, K, b

    def cost(self, i: int, w: Array) -> float:
        return float(self._solve(i, w)[0].min())

    def fit(self, i: int, w: Array) -> tuple[float, float, float]:
        """(τ, K, b) of the resample: τ at the vertex of the parabola through the SSE's
        smallest point and its neighbours."""
        sse, K, b = self._solve(i, w)
        g = int(np.argmin(sse))
        if 0 < g < len(self.taus) - 1:
            x, s = self.taus[g - 1 : g + 2], sse[g - 1 : g + 2]
            curv = s[0] - 2 * s[1] + s[2]
            if curv > 0:
                step = x[1] - x[0]
                off = 0.5 * step * (s[0] - s[2]) / curv
                frac = off / step
                k = K[g] + frac * (K[g + 1] - K[g] if frac > 0 else K[g] - K[g - 1])
                bb = b[g] + frac * (b[g + 1] - b[g] if frac > 0 else b[g] - b[g - 1])
                return float(x[1] + off), float(k), float(bb)
        return float(self.taus[g]), float(K[g]), float(b[g])


def _excitation(
    chans: dict[str, _Channel],
    d: int,
    fits: dict[str, tuple[float, float, float, float, float]],
    dt: float,
) -> dict[str, float]:
    """How much the recording says of the delay and of each channel's lag: the RMS change of
    the predicted velocity for one tick more delay / a lag 50 % longer (at least one tick
    longer), relative to the prediction's RMS; the best-excited channel's for the delay. The
    first second after the delay is left out: a start from rest is one step, and a long run
    at constant command after it says nothing more of the lag."""
    out: dict[str, float] = {}
    delay = 0.0
    skip = d + 1 + int(round(1.0 / dt))
    for name, ch in chans.items():
        tau, K = fits[name][0], fits[name][1]
        z = lagged(ch.u, tau, dt)
        base = delayed(z, d)[..., skip:]
        scale = max(float(np.sqrt(np.mean((K * base) ** 2))), 1e-300)
        later = delayed(z, d + 1)[..., skip:]
        delay = max(delay, float(np.sqrt(np.mean((K * (later - base)) ** 2))) / scale)
        slower = delayed(lagged(ch.u, max(1.5 * tau, tau + dt), dt), d)[..., skip:]
        out[f"{name} lag"] = float(np.sqrt(np.mean((K * (slower - base)) ** 2))) / scale
    out["command delay"] = delay
    return out


@dataclass
class CheckResult:
    """Open-loop replay of a recording's commands: position error RMS and max [m], heading
    error max [rad], for the identified plant and the ideal one."""

    identified: dict[str, float]
    ideal: dict[str, float]


def replay(rec: Recording, fit: Identified | None) -> Array:
    """The poses (N, T, 3) the recording's commands produce from its first pose through the
    identified plant (None: model (1) exactly), with its known m (or the fitted bias),
    integrated on the simulator's substeps with exact arcs."""
    dt, S = rec.dt, rec.substeps
    h = dt / S
    N, T, _ = rec.pose.shape
    vel = np.zeros((N, T - 1, 2, S))
    for j, name in enumerate(CHANNELS):
        u = rec.u[:, :-1, j]
        if fit is None:
            cmd = np.repeat(u[..., None], S, axis=-1)
        else:
            c = fit.channels[name]
            d = int(round(fit.delay_ticks.value))
            tau = c.tau.value
            ud = delayed(u, d)
            cmd = np.empty(u.shape + (S,))
            if tau > 0:
                a, beta = math.exp(-h / tau), tau / h * (1.0 - math.exp(-h / tau))
                # the wheel state at each substep's start, from rest
                sub = np.repeat(ud, S, axis=-1)
                w = lfilter([0.0, 1.0 - a], [1.0, -a], sub, axis=-1)
                cmd = ((1.0 - beta) * sub + beta * w).reshape(u.shape + (S,))
            else:
                cmd[...] = ud[..., None]
            cmd = c.efficiency.value * cmd
            if c.bias is not None:
                cmd = cmd - c.bias.value
        if rec.m is not None:
            mm = 0.5 * (rec.m[:, :-1, j] + rec.m[:, 1:, j])
            cmd = cmd - mm[..., None]
        vel[..., j, :] = cmd
    out = np.empty_like(rec.pose)
    x, y, psi = (rec.pose[:, 0, i].copy() for i in range(3))
    out[:, 0] = rec.pose[:, 0]
    for k in range(T - 1):
        for s in range(S):
            x, y, psi = arc_step(x, y, psi, vel[:, k, 0, s], vel[:, k, 1, s], h)
        out[:, k + 1] = np.stack([x, y, psi], axis=-1)
    return out


def pose_error(rec: Recording, poses: Array) -> dict[str, float]:
    """Position error RMS and max [m], heading error max [rad] of ``poses`` against the
    recording's, over every robot and tick."""
    e = np.hypot(poses[..., 0] - rec.pose[..., 0], poses[..., 1] - rec.pose[..., 1])
    dpsi = np.abs(np.angle(np.exp(1j * (poses[..., 2] - rec.pose[..., 2]))))
    return {
        "position_rms_m": float(np.sqrt(np.mean(e**2))),
        "position_max_m": float(e.max()),
        "heading_max_rad": float(dpsi.max()),
    }


def check(rec: Recording, fit: Identified) -> CheckResult:
    """The recording replayed through the identified plant and through the ideal one."""
    return CheckResult(
        identified=pose_error(rec, replay(rec, fit)), ideal=pose_error(rec, replay(rec, None))
    )


#: Name of the fragment `formctl identify` writes in the run folder unless told otherwise.
FRAGMENT = "identified-plant.yaml"


def fragment(fit: Identified, source: str) -> str:
    """The ``plant:`` YAML fragment of ``fit``, with a comment naming the recording and each
    value's 95 % interval (same fit, same bytes)."""
    import yaml

    lines = [f"# plant identified by formctl identify from {source}"]
    d = fit.delay_ticks
    lines.append(f"# command_delay {d.value:g} ticks [{d.low:g}, {d.high:g}] of dt = {fit.dt:g} s")
    for name, c in fit.channels.items():
        t, k = c.tau, c.efficiency
        lines.append(
            f"# {name}: tau {t.value:.4g} s [{t.low:.4g}, {t.high:.4g}], efficiency "
            f"{k.value:.4g} [{k.low:.4g}, {k.high:.4g}], R² {c.r2:.6f}"
        )
    lines.append("# as overrides: " + " ".join(f"--set '{a}'" for a in set_args(fit)))
    body = yaml.safe_dump({"plant": fit.plant()}, sort_keys=False, default_flow_style=False)
    return "\n".join(lines) + "\n" + body


def set_args(fit: Identified) -> list[str]:
    """The ``--set`` arguments of `formctl run` and `formctl sweep` that give a scenario the
    identified plant."""
    p = fit.plant()
    eff = ", ".join(f"{c}: {{bias: {e['bias']:g}}}" for c, e in p["efficiency"][0].items())
    return [
        f"plant.command_delay={p['command_delay']:g}",
        f"plant.actuator_tau={p['actuator_tau']:g}",
        f"plant.efficiency=[{{{eff}}}]",
    ]


def write_fragment(target: Path, text: str) -> None:
    """Write ``text`` to ``target`` atomically (a temporary name beside it, then rename)."""
    import os
    import tempfile

    from formctl.errors import RunError

    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, target)
    except OSError as exc:
        raise RunError(f"{target}: cannot write: {exc.strerror or exc}") from None
