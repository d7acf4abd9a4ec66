"""What a finished run's Θ − m says about its fast contour: diverged, limit cycle, noise-driven
or stable — told apart by mechanism, against what the linear theory of `formctl.stability`
predicts for the run's own scenario, not by a magnitude.

Per channel c (forward, heading), with r_c the measured steady RMS of Θ_c − m_c (the run's
``theta_residual_v_rms``, ``theta_residual_omega_rms``):

* **diverged** — the detector fired: a non-finite state, |Θ| beyond ``controller.theta_limit``
  or a tracking error beyond ``controller.diverge_error``;
* **stable** — every r_c is within `FACTOR` × what m's own motion leaves: a contour of time
  constant μ behind D + 1 ticks of delay, n filter stages of τ and a motor lag τ_a tracks a
  disturbance changing at |ṁ| ≤ ṁ_max (eq. 2) with an error of at most
  (μ + (D + 1)·dt + n·τ + τ_a)·ṁ_max (`lag_rms`; an upper estimate of the RMS, since it is the
  peak of a ramp's error), or within a floor of 10⁻³ × the Θ limit (no disturbance, no noise);
* **noise-driven** — more than that, and consistent with the noise: the loop is linearly
  stable (g = dt/μ below the critical gain of (22) in both channels) and every
  r_c ≤ `FACTOR` × √(σ_c² + lag_c²), σ_c the stationary RMS `formctl.stability.noise_rms`
  predicts for the run's pose and wheel noise (the simulator matches it within 15 %:
  tests/test_stability.py);
* **limit cycle** — an error neither m's motion nor the noise explains: where the root locus
  says the loop is unstable, no stationary error exists, so a run that stays bounded is held
  by the wheel-speed saturation — a sustained oscillation at the angle of c(z)'s unstable root
  at the run's gain (within 10 %: tests/test_regime.py; at the edge that is
  `formctl.stability.Loop.critical_frequency`); where it says stable, an error beyond
  `FACTOR` × the noise prediction.

`FACTOR` = 2 on the RMS (4 on the power): the noise prediction holds within 15 % and the lag
term is an upper estimate, while a saturated cycle's error is more than 10× that threshold
(column3 with 2–10 ticks of command delay, μ from 0.5× to 0.95× the edge, noise on or off:
Θ_ω − m_ω RMS 1.4–3.1 rad/s against thresholds of 0.03–0.1; stable runs 1.2× above the edge:
0.002–0.037 rad/s). The class is a function of the run's summary and its scenario; a sweep's
row carries it as ``regime`` (`formctl.sweep.exec.run_task`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

from formctl.differentiator import ORDER
from formctl.plant import loops_of, noise_of, outer_gains
from formctl.scenario import DisturbanceConfig, Scenario
from formctl.stability import Loop, Loops, Noise, noise_rms_many

#: The classes, mildest first (a point over seeds takes its worst seed's: `worst`).
REGIMES = ("stable", "noise_driven", "limit_cycle", "diverged")
#: How far the measured RMS may exceed the prediction and still be explained by it.
FACTOR = 2.0
#: Below this fraction of the Θ limit a residual is no oscillation at all.
QUIET = 1e-3


#: The scenario's fields other than the controller.
_NOT_CONTROLLER = tuple(f for f in Scenario.model_fields if f != "controller")

#: The classes a stable interval and the edge search's ``stable`` verdict exclude.
UNSTABLE = ("limit_cycle", "diverged")


def unstable(row: Mapping[str, Any]) -> bool:
    """Whether a sweep's row is one the stable interval and the edge search exclude: its
    ``regime`` is a limit cycle or diverged (a row without one: whether it diverged)."""
    regime = row.get("regime")
    return bool(row.get("diverged")) if regime is None else regime in UNSTABLE


def worst(regimes: list[str]) -> str:
    """A point's class over its seeds: the most severe of theirs."""
    return max(regimes, key=REGIMES.index) if regimes else "stable"


def lag_rms(s: Scenario) -> tuple[float, float]:
    """(v [m/s], ω [rad/s]): the upper estimate of the error m's motion leaves in scenario
    ``s``'s contour, (μ + (D + 1)·dt + n·τ + τ_a)·ṁ_max per channel (module docstring)."""
    return _lag(s, _rate_bounds(s.disturbance, s.formation.robots))


def _rate_bounds(d: DisturbanceConfig, robots: int) -> tuple[float, float]:
    """ṁ_max (v [m/s²], ω [rad/s²]): the largest rate bound (eq. 2) over the robots."""
    bounds = d.bounds(robots)
    return max(b["dm_v_max"] for b in bounds), max(b["dm_omega_max"] for b in bounds)


def _lag(s: Scenario, rate: tuple[float, float]) -> tuple[float, float]:
    """`lag_rms` of ``s`` for its ṁ_max ``rate`` (v [m/s²], ω [rad/s²]): (v [m/s], ω [rad/s])."""
    c = s.controller
    dc, dp = (0, 0) if c.predict else s.plant.delay_ticks(s.time.dt)
    d = c.differentiator
    lag = c.mu + (dc + dp + 1) * s.time.dt + ORDER[d.kind] * d.tau + s.plant.actuator_tau
    return lag * rate[0], lag * rate[1]


def classify(s: Scenario, metrics: Mapping[str, Any]) -> str:
    """The class of a finished run of scenario ``s`` from its summary ``metrics``
    (`formctl.loop.metrics.MetricAccumulator.summary`): one of `REGIMES`."""
    return classify_many([s], [metrics])[0]


def classify_many(scenarios: Sequence[Scenario], metrics: Sequence[Mapping[str, Any]]) -> list[str]:
    """`classify` of each run (a sweep's batch): the noise predictions of the runs that share
    a contour and a noise (every μ of a sweep) made together (`noise_rms_many`), what the runs
    share (their disturbance's bounds, their noise) found once."""
    out: list[str] = []
    rates: dict[tuple[int, int], tuple[float, float]] = {}  # id(disturbance), robots → ṁ_max
    noises: dict[tuple[Any, ...], Noise] = {}
    # runs to decide with the noise prediction, by contour, noise and dt
    pending: dict[tuple[int, Noise, float], list[tuple[int, Scenario, Any, Any]]] = {}
    contours: dict[int, Loops] = {}
    for i, (s, m) in enumerate(zip(scenarios, metrics, strict=True)):
        if m.get("diverged"):
            out.append("diverged")
            continue
        r = (m.get("theta_residual_v_rms"), m.get("theta_residual_omega_rms"))
        if not s.controller.adaptive or not all(isinstance(x, int | float) for x in r):
            out.append("stable")  # no Θ, or no steady regime measured
            continue
        res = (float(r[0]), float(r[1]))  # type: ignore[arg-type]
        if not all(math.isfinite(x) for x in res):
            out.append("diverged")
            continue
        key = (id(s.disturbance), s.formation.robots)
        if key not in rates:
            rates[key] = _rate_bounds(s.disturbance, s.formation.robots)
        lag = _lag(s, rates[key])
        limit = s.controller.theta_limit
        if all(res[k] <= max(FACTOR * lag[k], QUIET * limit[k]) for k in range(2)):
            out.append("stable")
            continue
        dt = s.time.dt
        if dt / s.controller.mu >= min(_critical(s)):
            out.append("limit_cycle")  # no stationary error exists: the saturation holds it
            continue
        out.append("")  # decided below, with the noise prediction
        shared = _noise_key(s)
        if shared not in noises:
            noises[shared] = noise_of(s)
        loops = loops_of(s)
        contours[id(loops)] = loops
        pending.setdefault((id(loops), noises[shared], dt), []).append((i, s, res, lag))
    for (loops_id, noise, dt), runs in pending.items():
        mu = [s.controller.mu for _, s, _, _ in runs]
        for (i, s, res, lag), sigma in zip(
            runs, noise_rms_many(mu, dt, contours[loops_id], noise), strict=True
        ):
            out[i] = _explained(s, res, sigma, lag)
    return out


def _explained(
    s: Scenario, res: tuple[float, float], sigma: tuple[float, float], lag: tuple[float, float]
) -> str:
    """Noise-driven when each residual ``res`` is within `FACTOR` × √(σ² + lag²) (or the
    floor), σ the noise prediction ``sigma``; else a limit cycle."""
    limit = s.controller.theta_limit
    explained = (max(FACTOR * math.hypot(sigma[k], lag[k]), QUIET * limit[k]) for k in range(2))
    if all(x <= e for x, e in zip(res, explained, strict=True)):
        return "noise_driven"
    return "limit_cycle"


def _noise_key(s: Scenario) -> tuple[Any, ...]:
    """What `noise_of` reads of ``s``: every section but the controller (by identity: the
    points of a sweep share the sections no swept field changes) and the Θ limit."""
    return (*(id(getattr(s, f)) for f in _NOT_CONTROLLER), tuple(s.controller.theta_limit))


def _critical(s: Scenario) -> tuple[float, float]:
    """Scenario ``s``'s critical gain g* per channel (forward, heading)."""
    c = s.controller
    dc, dp = (0, 0) if c.predict else s.plant.delay_ticks(s.time.dt)
    d = c.differentiator
    return _critical_gains(s.time.dt, d.kind, d.tau, dc, dp, s.plant.actuator_tau, outer_gains(s))


@functools.lru_cache(maxsize=4096)
def _critical_gains(
    dt: float, kind: str, tau: float, dc: int, dp: int, lag: float, outer: tuple[float, float]
) -> tuple[float, float]:
    """Each channel's critical gain g* (`Loop.critical_gain`), kept for the runs that share it
    (every μ of a sweep)."""
    v, w = (Loop.of(dt, kind, tau, dc, dp, lag, o).critical_gain() for o in outer)
    return v, w
