"""The fit of a recording's plant (`identify`, the method in `formctl.identify`), with the
recording's excitation of each parameter judged against `EXCITATION`."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from formctl.errors import InputError
from formctl.identify.channel import Channel, Window, refine
from formctl.identify.estimates import ChannelFit, Estimate, Identified
from formctl.identify.noise import noise_of
from formctl.identify.prediction import delayed, lagged
from formctl.identify.recording import CHANNELS, OFF_PERIOD, Array, Recording
from formctl.identify.wheels import WHEELS, to_wheels

#: Smallest RMS change of the predicted velocity, relative to its RMS, that one tick more
#: delay or a 50 % longer lag must make for the recording to say anything of them: a floor
#: (constant commands make 0), not a test; the intervals say how well each is known.
EXCITATION = 0.01


#: Smallest RMS of a channel's command changes for its efficiency to be identified
#: [m/s, rad/s]: a tenth of a wheel step per tick; the wheel channels' [m/s] like v's.
MIN_COMMAND = (1e-3, 1e-2)

#: Smallest share of the velocity samples that must be on time (`Recording.kept`) for a
#: fixed-period plant to be fitted to them.
MIN_KEPT = 0.5


class NotExcitedError(InputError):
    """The recording does not excite a parameter: one line naming it and why."""


def identify(
    rec: Recording,
    *,
    max_delay: float = 0.5,
    resamples: int = 200,
    seed: int = 0,
    smooth: float = 0.0,
    wheels: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Identified:
    """The plant of recording ``rec``: command delay up to ``max_delay`` [s], each channel's lag
    and efficiency (and bias where m is unknown), each with its 95 % interval from
    ``resamples`` block-bootstrap draws (seeded: the same recording gives the same numbers).
    ``smooth`` [s]: fit the velocities and predictions averaged over that long (`smoothed`),
    for a pose stream that repeats or skips frames against the control ticks. ``wheels``: the
    efficiency per wheel (channels left, right: each wheel's ground speed, `to_wheels`) rather
    than per body channel (v, ω) — unequal wheels (radii, motors) couple v and ω, which one
    efficiency per body channel cannot represent, and a per-wheel one exactly does.
    ``progress(done, resamples)`` after each bootstrap draw. NotExcitedError where the
    recording does not excite a parameter."""
    dt = rec.dt
    box = max(int(round(smooth / dt)), 1)
    meas = rec.velocities()  # (N, T−1, 2)
    ticks = meas.shape[1]
    m = None if rec.m is None else 0.5 * (rec.m[:, :-1] + rec.m[:, 1:])
    cmd = rec.u[:, :-1]
    names = CHANNELS
    if wheels:
        L2 = rec.axles()
        meas, cmd, names = to_wheels(meas, L2), to_wheels(cmd, L2), WHEELS
        m = None if m is None else to_wheels(m, L2)
    bias = m is None
    chans: dict[str, Channel] = {}
    for j, name in enumerate(names):
        u = cmd[..., j]
        spread = float(np.sqrt(np.mean((u - u.mean()) ** 2)))
        level = float(np.sqrt(np.mean(u**2)))
        floor = MIN_COMMAND[0] if wheels else MIN_COMMAND[j]
        if (spread if bias else level) < floor:
            raise NotExcitedError(
                f"the recording does not excite the {name} channel: its command varies by "
                f"{spread:.2g} RMS (needs ≥ {floor:g}); its efficiency is unknown"
            )
        y = meas[..., j] + (0.0 if m is None else m[..., j])
        chans[name] = Channel(y, u, dt, bias, box)
    D = max(0, min(int(round(max_delay / dt)), ticks // 4))
    kept = rec.kept(box)  # None: every tick on time, every sample counts
    weights = np.ones(ticks) if kept is None else kept
    late = (  # the samples left out, and why
        ""
        if kept is None
        else f"{ticks - int(kept.sum())} of {ticks} velocity samples within {box} tick(s) of a "
        f"tick whose interval was off the {dt:g} s period by more than {OFF_PERIOD:.0%} (a "
        "missed deadline)"
    )
    if kept is not None and kept.sum() < MIN_KEPT * ticks:
        raise NotExcitedError(
            f"{late}: a fixed-period plant needs at least {MIN_KEPT:.0%} of the samples "
            "outside them"
        )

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

    d, grid = best_delay(weights, range(D + 1))
    fits: dict[str, tuple[float, float, float, float, float]] = {}
    for name, ch in chans.items():
        tau = refine(ch, d, weights, grid[name])
        z = delayed(ch.pred(tau)[None], d)[..., d:]
        sse, K, b = ch.sse(z, weights[d:])
        y = ch.y[:, d:]
        if kept is None:
            tss, size = float(((y - y.mean()) ** 2).sum()), y.size
        else:
            tss, size = ch.tss(np.concatenate([np.zeros(d), kept[d:]])), y.shape[0] * kept[d:].sum()
        fits[name] = (tau, float(K[0]), float(b[0]), 1.0 - float(sse[0]) / tss,
                      math.sqrt(float(sse[0]) / size))  # fmt: skip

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
    boot = {name: Window(ch, fits[name][0], near, near[-1]) for name, ch in chans.items()}
    draws: dict[str, list[tuple[float, float, float]]] = {c: [] for c in chans}
    delays = []
    for r in range(resamples):
        w = np.zeros(ticks)
        for s in rng.integers(0, starts, nblocks):
            w[s : s + block] += 1.0
        if kept is not None:
            w *= kept
        costs = [sum(boot[c].cost(i, w) for c in chans) for i in range(len(near))]
        i = int(np.argmin(costs))
        delays.append(near[i])
        for name in chans:
            draws[name].append(boot[name].fit(i, w))
        if progress is not None:
            progress(r + 1, resamples)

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
    fit = Identified(
        dt=dt,
        delay_ticks=interval(float(d), [float(x) for x in delays]),
        channels=channels,
        ticks=ticks,
        robots=meas.shape[0],
        known_m=not bias,
        excitation=excitation,
    )
    fit.slip, fit.wheel_noise, why = noise_of(rec, fit, resamples, seed, white=box == 1)
    if why is not None:
        fit.notes["wheel noise"] = why
    if kept is not None:
        fit.notes["late ticks"] = f"{late}: left out"
    return fit


def _excitation(
    chans: dict[str, Channel],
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
