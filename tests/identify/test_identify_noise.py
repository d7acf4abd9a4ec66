"""`formctl identify` estimates the wheels' noise and the robots' lateral slip beside the plant.

The known plant: column3 simulated with the plant of tests/identify/test_identify.py plus a
white noise of 20 steps/s on each wheel and a lateral slip of 4 mm/s (``plant.wheel_noise``,
``plant.slip``) on the simulator's true poses: identify's model of both is the kernel's (one
wheel draw per tick, after the lag; a constant sideways velocity), so each is recovered within
the done-when's 10 % (measured over 10 s: 20.0 steps/s, 4.00 mm/s). A pose stream's own white
noise adds to the residual at lag 0 and takes half of that at lag 1; the wheel noise estimate
c₀ + 2c₁ leaves it out, while the residual's variance alone would not.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from formctl import identify as ident
from formctl.cli import app
from formctl.identify.noise import residuals
from formctl.scenario import load_scenario
from tests.identify.test_identify import simulate

PLANT = [
    "--set", "plant.command_delay=0.03",
    "--set", "plant.actuator_tau=0.05",
    "--set", "plant.efficiency=[{v: {bias: 0.85}}]",
    "--set", "plant.wheel_noise=20",
    "--set", "plant.slip=[{bias: 0.004}]",
    "--set", "disturbance.scale=0",
]  # fmt: skip


@pytest.fixture(scope="module")
def column3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate(tmp_path_factory.mktemp("noise"), "column3", plant=PLANT)


def test_wheel_noise_and_slip_are_identified(column3: Path) -> None:
    result = CliRunner().invoke(app, ["identify", str(column3), "--resamples", "50", "--json"])
    assert result.exit_code == 0, result.output
    fit = json.loads(result.stdout)
    for key, truth in (("wheel_noise", 20.0), ("slip", 0.004)):
        est = fit[key]
        assert est["value"] == pytest.approx(truth, rel=0.1), key
        assert est["low"] <= est["value"] <= est["high"]
    assert fit["plant"]["wheel_noise"] == pytest.approx(20.0, rel=0.1)
    assert fit["plant"]["slip"] == [{"bias": pytest.approx(0.004, rel=0.1)}]
    args = ident.set_args(ident.identify(ident.read_run(column3), resamples=20))
    root = Path(ident.__file__).parents[1]
    s = load_scenario(root / "scenarios" / "column3.yaml", args)
    assert s.plant.wheel_noise == pytest.approx(20.0, rel=0.1)
    assert s.plant.slip_for(0).bias == pytest.approx(0.004, rel=0.1)


def test_a_noise_free_plant_gets_no_noise_and_no_slip() -> None:
    """The plant of test_identify.py's recordings, without noise: neither enters the fragment."""
    rec = noisy(sigma=0.0, pose=0.0)
    fit = ident.identify(rec, resamples=20)
    assert fit.wheel_noise is not None and fit.wheel_noise.value < 0.01
    assert "wheel_noise" not in fit.plant() and "slip" not in fit.plant()


def noisy(sigma: float, pose: float, seed: int = 5) -> ident.Recording:
    """One robot, 6000 ticks of square waves, delay 2 ticks, no lag, K = 1: its wheels get a
    white noise of ``sigma`` steps/s per tick, its poses one of ``pose`` m (and rad)."""
    rng = np.random.default_rng(seed)
    T, dt, L2 = 6000, 0.01, 0.0265
    t = np.arange(T) * dt
    u = np.stack(
        [0.06 + 0.03 * np.sign(np.sin(2 * np.pi * t / 1.3)), 0.8 * np.sign(np.sin(t / 0.33))], 1
    )[None]
    mps = 2 * np.pi * 0.0205 / 1000
    w = ident.to_wheels(u, np.array([[L2]])) + sigma * mps * rng.standard_normal((1, T, 2))
    one = ident.Estimate(0.0, 0.0, 0.0)
    chans = {
        c: ident.ChannelFit(tau=one, efficiency=ident.Estimate(1, 1, 1), bias=None, r2=1, rms=0)
        for c in ident.CHANNELS
    }
    truth = ident.Identified(dt, ident.Estimate(2, 2, 2), chans, 0, 1, True)
    moved = ident.Recording(dt=dt, pose=np.zeros((1, T, 3)), u=ident.to_body(w, np.array([[L2]])),
                            m=np.zeros((1, T, 2)))  # fmt: skip
    pose = ident.replay(moved, truth) + pose * rng.standard_normal((1, T, 3))
    return ident.Recording(dt=dt, pose=pose, u=u, m=np.zeros((1, T, 2)))


def test_white_pose_noise_does_not_raise_the_wheel_noise() -> None:
    """20 steps/s on the wheels (2.6 mm/s) under 0.02 mm of pose noise per frame, whose
    differenced velocity noise (2.8 mm/s) is as large: c₀ + 2c₁ gives 20 within 10 %, the
    residual's RMS alone 1.47× too much (measured: 20.6 [19.95, 21.2], RMS 29.4)."""
    rec = noisy(sigma=20.0, pose=2e-5)
    fit = ident.identify(rec, resamples=50)
    assert fit.wheel_noise is not None
    assert fit.wheel_noise.value == pytest.approx(20.0, rel=0.1)
    assert fit.wheel_noise.low <= 20.0 <= fit.wheel_noise.high
    rho, skip = residuals(rec, fit)
    assert np.sqrt(np.mean(rho[:, skip:] ** 2)) > 1.3 * 20.0


def test_averaged_poses_leave_the_wheel_noise_unestimated(column3: Path) -> None:
    result = CliRunner().invoke(
        app, ["identify", str(column3), "--smooth", "0.05", "--resamples", "20", "--json"]
    )
    assert result.exit_code == 0, result.output
    fit = json.loads(result.stdout)
    assert fit["wheel_noise"] is None and "smooth" in fit["notes"]["wheel noise"]
    assert "wheel_noise" not in fit["plant"]
