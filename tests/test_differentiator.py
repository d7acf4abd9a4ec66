"""The filtered differentiator on known signals: noise bound and lag from the filter's equations."""

import numpy as np
import pytest

from formctl.differentiator import differentiate, stage_gain

DT, TAU = 0.01, 0.03


def straight(v, ticks, noise=0.0, seed=0):
    t = np.arange(ticks) * DT
    poses = np.zeros((ticks, 1, 1, 3))
    poses[:, 0, 0, 0] = v(t) if callable(v) else v * t
    rng = np.random.default_rng(seed)
    poses[..., :2] += noise * rng.standard_normal(poses[..., :2].shape)
    return t, poses


def test_constant_speed_with_noise_has_the_predicted_spread():
    sigma = 0.0005
    _, poses = straight(0.1, 40_000, noise=sigma)
    est = differentiate(poses, DT, "lowpass", TAU)[100:, 0, 0, 0]
    a = stage_gain(DT, TAU)
    # One stage on a differenced white noise: std = σ/dt · α · sqrt(2 / (2 − α)).
    predicted = sigma / DT * a * np.sqrt(2 / (2 - a))
    assert est.mean() == pytest.approx(0.1, abs=3 * predicted / np.sqrt(len(est) / 10))
    assert est.std() == pytest.approx(predicted, rel=0.05)
    raw = differentiate(poses, DT, "difference", TAU)[100:, 0, 0, 0]
    assert raw.std() == pytest.approx(np.sqrt(2) * sigma / DT, rel=0.03)
    assert est.std() < raw.std() / 4


@pytest.mark.parametrize("kind,stages", [("difference", 0), ("lowpass", 1), ("tracking", 2)])
def test_ramp_lag_matches_the_filter(kind, stages):
    acc = 0.2  # v(t) = acc·t
    t, poses = straight(lambda t: 0.5 * acc * t**2, 2000)
    est = differentiate(poses, DT, kind, TAU)[:, 0, 0, 0]
    a = stage_gain(DT, TAU)
    # Backward difference: half a tick; each stage: (1 − α)/α ticks.
    lag = DT / 2 + stages * (1 - a) / a * DT
    measured = t[-1] - est[-1] / acc
    assert measured == pytest.approx(lag, rel=0.02)


def test_heading_rate_through_the_wrap():
    ticks = 1000
    poses = np.zeros((ticks, 1, 1, 3))
    psi = 3.0 + 0.5 * np.arange(ticks) * DT  # crosses π
    poses[:, 0, 0, 2] = np.angle(np.exp(1j * psi))  # wrapped measurements
    est = differentiate(poses, DT, "lowpass", TAU)[300:, 0, 0, 1]  # past the start-up (10 τ)
    assert np.allclose(est, 0.5, atol=1e-9)
