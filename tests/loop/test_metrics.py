"""The formation verdict is a function of the true poses and the scenario alone
(`formctl.loop.metrics`): every follower's prescribed position is placed from the leader's
*true* pose, never from the noisy, delayed pose its controller saw, and the sweep's in-loop
accumulation and a run's recorded blocks compute it with one compiled function."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from formctl.loop.runner import simulate
from formctl.scenario import load_scenario

BUNDLED = Path(__file__).resolve().parents[2] / "formctl" / "scenarios"


def test_the_verdict_does_not_see_the_sensor_noise_the_controller_saw():
    """With noise-free sensing every reference the controller chased is placed from the true
    leader, so the formation error and the controller tracking error are one number. With the
    camera's noise they part: the references carry the noise (a 0.5 mm, 3 mrad camera moves a
    follower's reference by the leader's noise and by 0.2 m × 3 mrad = 0.6 mm of heading-borne
    offset), while the formation error measures the follower against the place the true leader
    gives it."""
    quiet = load_scenario(
        BUNDLED / "column3.yaml",
        ["time.duration=25", "sensing.noise_xy=0", "sensing.noise_psi=0"],
    )
    a = simulate([quiet], keep=False).summary()[0]
    assert a["controller_tracking_error_max_m"] == a["formation_error_max_m"]
    noisy = load_scenario(BUNDLED / "column3.yaml", ["time.duration=25"])
    b = simulate([noisy], keep=False).summary()[0]
    assert b["controller_tracking_error_max_m"] > b["formation_error_max_m"] + 5e-4


@pytest.mark.parametrize("name", sorted(p.stem for p in BUNDLED.glob("*.yaml")))
def test_the_sweep_accumulates_the_metrics_a_run_records(name):
    """A sweep accumulates the metrics inside the compiled loop without a time series; a run
    records every tick and evaluates blocks (`formctl.kernels.block_metrics`). Both call
    `formctl.kernels.metrics_variant`: on every bundled scenario (ideal and measured plants)
    they agree to 1e-12 relative."""
    s = load_scenario(BUNDLED / f"{name}.yaml")
    over = ["time.duration=" + str(min(s.time.duration, 2 * s.time.settle + 1))]
    s = load_scenario(BUNDLED / f"{name}.yaml", over)
    base = s.model_copy(update={"controller": s.controller.model_copy(update={"adaptive": False})})
    lean = simulate([s, base], keep=False).summary()
    full = simulate([s, base], keep=True).summary()
    for row_lean, row_full in zip(lean, full, strict=True):
        for key, want in row_full.items():
            got = row_lean[key]
            if isinstance(want, float):
                assert np.isclose(got, want, rtol=1e-12, atol=0), (name, key, got, want)
            else:
                assert got == want, (name, key)
