"""formctl.regime: a finished run's class by mechanism — a saturated limit cycle oscillates at
the frequency of the loop's unstable root, a noise-driven loop has the error `noise_rms`
predicts, and only a run that neither m's motion nor the noise explains is called unstable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formctl.loop.runner import simulate
from formctl.plant import loops_of, noise_of
from formctl.regime import REGIMES, classify, classify_many, lag_rms, unstable, worst
from formctl.scenario import load_scenario
from formctl.stability import noise_rms

SHORT = ["time.duration=20", "time.settle=10"]


def _column3(*sets: str):
    return load_scenario("formctl/scenarios/column3.yaml", [*SHORT, *sets])


@pytest.mark.parametrize(("delay", "mu"), [(0.02, 0.015), (0.05, 0.03)])
def test_a_limit_cycle_oscillates_at_the_unstable_roots_frequency(delay, mu):
    """column3 with 2 and 5 ticks of command delay, μ 0.6–0.8× its edge: the heading loop's
    c(z) (22) has a root outside the circle (modulus 1.03), so no stationary error exists; the
    run does not trip the detector (the wheel-speed saturation bounds the growth) and Θ_ω − m_ω
    swings at that root's angle, within 10 % (the saturation's describing function shifts it a
    little): a limit cycle."""
    s = _column3(f"plant.command_delay={delay}", f"controller.mu={mu}")
    run = simulate([s], keep=True)
    (g,) = run.summary()
    assert not g["diverged"] and classify(s, g) == "limit_cycle"
    roots = np.roots(loops_of(s)[1].characteristic(s.time.dt / mu))
    root = roots[np.abs(roots).argmax()]
    assert abs(root) > 1.0
    ts = run.timeseries(["adaptive"])
    steady = ts[(ts.robot == 0) & (ts.t >= s.time.settle)]
    e = (steady.theta_omega - steady.m_omega).to_numpy()
    power = np.abs(np.fft.rfft((e - e.mean()) * np.hanning(len(e)))) ** 2
    w = np.fft.rfftfreq(len(e)) * 2 * math.pi  # rad per tick
    assert w[power.argmax()] == pytest.approx(abs(np.angle(root)), rel=0.1)


@pytest.mark.parametrize("psi", [0.001, 0.006])
def test_a_noisy_loop_inside_the_root_locus_is_noise_driven(psi):
    """column3 with |Θ| allowed to 2 m/s and 40 rad/s at μ = 0.001 (1.2× the root-locus edge
    0.00083): the heading error's RMS is what `noise_rms` predicts for the camera's noise
    (within 10 %), 1 to 6 rad/s — a stable loop amplifying its sensor, not an oscillation.
    Without the noise the same loop is stable."""
    s = _column3(
        f"sensing.noise_psi={psi}", "controller.theta_limit=[2, 40]", "controller.mu=0.001"
    )
    (g,) = simulate([s], keep=False).summary()
    sigma = noise_rms(0.001, s.time.dt, loops_of(s), noise_of(s))
    assert g["theta_residual_omega_rms"] == pytest.approx(sigma[1], rel=0.1)
    assert g["theta_residual_omega_rms"] > 0.9  # above any fixed line between 1 and 6 rad/s
    assert classify(s, g) == "noise_driven"
    quiet = s.model_copy(
        update={"sensing": s.sensing.model_copy(update={"noise_xy": 0.0, "noise_psi": 0.0})}
    )
    (q,) = simulate([quiet], keep=False).summary()
    assert classify(quiet, q) == "stable"


def test_an_error_beyond_the_noise_and_the_lag_is_a_limit_cycle():
    """At μ = 0.05 (linearly stable) an error the noise explains (its predicted RMS) is
    noise-driven, 2.5× it is not; within 2× m's lag term it is stable; the detector's verdict
    and a non-finite residual are diverged."""
    s = _column3()
    sigma = noise_rms(0.05, s.time.dt, loops_of(s), noise_of(s))
    lag = lag_rms(s)
    explained = [math.hypot(x, y) for x, y in zip(sigma, lag, strict=True)]

    def metrics(v: float, w: float, diverged: bool = False) -> dict[str, object]:
        return {"diverged": diverged, "theta_residual_v_rms": v, "theta_residual_omega_rms": w}

    assert classify(s, metrics(lag[0], lag[1])) == "stable"
    assert classify(s, metrics(*explained)) == "noise_driven"
    assert classify(s, metrics(explained[0], 2.5 * explained[1])) == "limit_cycle"
    assert classify(s, metrics(2.5 * explained[0], explained[1])) == "limit_cycle"
    assert classify(s, metrics(0.0, 0.0, diverged=True)) == "diverged"
    assert classify(s, metrics(float("nan"), 0.0)) == "diverged"


def test_a_point_takes_its_worst_seeds_class_and_the_unstable_ones_are_excluded():
    assert worst(["stable", "noise_driven", "stable"]) == "noise_driven"
    assert worst(["noise_driven", "limit_cycle", "diverged"]) == "diverged"
    assert [unstable({"regime": r, "diverged": False}) for r in REGIMES] == [
        False,
        False,
        True,
        True,
    ]
    assert unstable({"diverged": True}) and not unstable({"diverged": False})


def test_a_batch_of_runs_is_classed_as_each_run_alone():
    """column3 with 2 ticks of command delay and with its camera noise doubled, μ from half
    the root-locus edge to 1 s, residuals from 10⁻⁵ to 10 in both channels, one diverged run
    and one without a steady regime, mixed in one batch: every class comes out, and each
    run's is what `classify` gives it alone."""
    delayed = _column3("plant.command_delay=0.02")
    noisy = _column3("sensing.noise_psi=0.006", "sensing.noise_xy=0.001")
    runs, summaries = [], []
    for base in (delayed, noisy):
        for mu in np.geomspace(0.0004, 1.0, 12).tolist():
            s = base.model_copy(
                update={"controller": base.controller.model_copy(update={"mu": mu})}
            )
            for v, w in [(1e-5, 1e-5), (1e-3, 0.02), (0.01, 0.3), (0.05, 1.0), (1.0, 10.0)]:
                runs.append(s)
                summaries.append(
                    {"diverged": False, "theta_residual_v_rms": v, "theta_residual_omega_rms": w}
                )
    runs += [delayed, noisy]
    summaries += [{"diverged": True}, {"diverged": False, "theta_residual_v_rms": None}]
    together = classify_many(runs, summaries)
    assert together == [classify(s, m) for s, m in zip(runs, summaries, strict=True)]
    assert set(together) == set(REGIMES)
