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


def _judged(s, poses: np.ndarray) -> np.ndarray:
    """formation_error (K, N) [m] of poses (K, N, 3) on the scenario's clock, ticks with a NaN
    pose unknown (as `formctl evaluate` records a recording with gaps: the planner's leader
    held at its last known position)."""
    from formctl.controller import ControlOutput
    from formctl.loop.batch import build_batch, recorder

    batch = build_batch([s])
    rec, planner = recorder(batch, keep=True), batch.planner
    K, N = poses.shape[:2]
    planner.reset(poses[:1, 0, 0], poses[:1, 0, 1])
    last = poses[0, 0, :2]
    nan2, nan1 = np.full((1, N, 2), np.nan), np.full((1, N), np.nan)
    for k in range(K):
        if np.isfinite(poses[k, 0]).all():
            last = poses[k, 0, :2]
        ref = planner.plan(k * s.time.dt, last[:1], last[1:])
        out = ControlOutput(u=nan2, theta=nan2, F_psi=nan1, psi_rate=nan1,
                            psi_ref=ref.heading, diverged=np.zeros(1, bool))  # fmt: skip
        rec.record(k * s.time.dt, poses[None, k], ref, out, None)
    return rec.columns(["recording"])["formation_error"].reshape(K, N)


def test_after_a_gap_the_places_catch_up_with_the_leader():
    """A 2 s gap in every robot's poses holds the metric's leader progress; the leader moves
    Δs = 0.12 m meanwhile, and one Newton step along the tangent of column3's sinusoid there
    (κ ≈ 1.5 /m) falls short by κ²Δs³/6 ≈ 0.6 mm (with one step alone the formation error
    after the gap is 0.26 mm off). The steps the progress takes when the poses return bring it
    to the projection, so from the first tick after the gap the formation error is the
    ungapped one (to 1e-6 m; a tick's 0.6 mm leaves κ²(0.6 mm)³/6 ≈ 1e-10 m)."""
    s = load_scenario(BUNDLED / "column3.yaml", ["time.duration=12", "time.settle=2"])
    cols = simulate([s], keep=True).recorder.columns(["adaptive"])
    K, N = s.time.ticks, s.formation.robots
    poses = np.stack([cols[c].reshape(K, N) for c in ("x", "y", "psi")], axis=2)
    full = _judged(s, poses)
    gap = poses.copy()
    gap[400:600] = np.nan  # 4 s ≤ t < 6 s
    gapped = _judged(s, gap)
    assert np.isnan(gapped[400:600]).all()
    np.testing.assert_allclose(gapped[600:], full[600:], rtol=0, atol=1e-6)
