"""The sweep block as structure of arrays (`kernels.sweep_soa_block`) against the variant-by-
variant one (`kernels.sweep_block`): the same maths in the same order, so the same bits — every
metric of every variant, diverged ones included (divergence tick, stable interval) — on the
laws, formations and paths a sweep meets, with divergences in the first and in later blocks."""

from pathlib import Path

import numpy as np
import pytest

from formctl import kernels
from formctl.loop.fused import run_fused
from formctl.loop.runner import build_batch, recorder, simulator
from formctl.scenario import Scenario, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "formctl" / "scenarios"


def _with(s: Scenario, **controller: object) -> Scenario:
    return s.model_copy(update={"controller": s.controller.model_copy(update=controller)})


def _run(scen: list[Scenario], lanes: bool) -> tuple[list[dict], np.ndarray, np.ndarray]:
    batch = build_batch(scen)
    sim = simulator(batch)
    result = run_fused(
        batch, sim, recorder(batch, False, sim.block), scen[0].time.ticks, lanes=lanes
    )
    return result.summary(), sim.true.copy(), result.controller.theta.copy()


def _same(a: list[dict], b: list[dict]) -> bool:
    """Rows equal to the last bit (NaN equal to NaN)."""
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for k in x:
            u, v = x[k], y[k]
            if isinstance(u, float) and isinstance(v, float) and np.isnan(u) and np.isnan(v):
                continue
            assert u == v, (k, u, v)
    return True


@pytest.mark.parametrize(
    ("name", "over", "controller"),
    [
        ("column3.yaml", ["time.duration=8", "time.settle=2"], {}),
        ("column3.yaml", ["time.duration=8", "time.settle=2"], {"law": "integral"}),
        ("column3.yaml", ["time.duration=3", "time.settle=1"], {"law": "none"}),
        ("wedge5-spline.yaml", ["time.duration=6", "time.settle=2"], {}),
        ("polyline3.yaml", ["time.duration=6", "time.settle=2"], {}),
    ],
)
def test_lanes_give_the_bits_of_the_variant_by_variant_block(name, over, controller):
    """μ from far below the discrete bound (diverges at once) to far above it: variants
    diverge in the first block, in later ones (8 s is three blocks of 256 ticks) or never."""
    s = load_scenario(SCENARIOS / name, over)
    if controller.get("law") == "integral":  # k_i from gentle to far beyond stability
        scen = [_with(s, ki=float(k), **controller) for k in np.logspace(-1, 4, 23)]
    else:
        scen = [_with(s, mu=float(m), **controller) for m in np.logspace(-4, 0, 23)]
    gains_path = build_batch(scen[:1])
    assert kernels.soa_supported(_gains(scen[:1]), gains_path.paths.kernel_args()), (
        "the lanes must cover this batch"
    )
    by_variant, true_v, theta_v = _run(scen, lanes=False)
    by_lanes, true_l, theta_l = _run(scen, lanes=True)
    assert _same(by_variant, by_lanes)
    assert np.array_equal(true_v, true_l, equal_nan=True)
    assert np.array_equal(theta_v, theta_l, equal_nan=True)
    diverged = [r["diverged"] for r in by_lanes]
    if controller.get("law") != "none":
        assert any(diverged) and not all(diverged)  # the comparison covers both kinds


def _gains(scen: list[Scenario]):
    from formctl.controller import Controller

    batch = build_batch(scen)
    return Controller(batch.params, batch.initial.shape[1]).gains(scen[0].time.dt)


def test_lanes_are_deterministic():
    s = load_scenario(SCENARIOS / "column3.yaml", ["time.duration=4", "time.settle=1"])
    scen = [_with(s, mu=float(m)) for m in np.logspace(-3, 0, 9)]
    first, second = _run(scen, True), _run(scen, True)
    assert first[0] == second[0]
    assert first[1].tobytes() == second[1].tobytes()


def test_batches_the_lanes_do_not_cover_run_variant_by_variant():
    """Latency compensation and sharp polylines stay with `sweep_block`."""
    over = ["time.duration=2", "time.settle=1", "trajectory.corner_radius=0"]
    s = load_scenario(SCENARIOS / "polyline3.yaml", over)
    batch = build_batch([s])
    sharp = batch.paths.kernel_args()
    assert int(sharp.knot_ptr[-1]) > 0
    assert not kernels.soa_supported(_gains([s]), sharp)
    c = load_scenario(SCENARIOS / "column3.yaml", ["time.duration=2", "time.settle=1"])
    gains = _gains([c])
    smooth = build_batch([c]).paths.kernel_args()
    assert kernels.soa_supported(gains, smooth)
    assert not kernels.soa_supported(gains._replace(predict=np.ones_like(gains.predict)), smooth)


def test_warm_up_compiles_both_sweep_blocks():
    """`formctl compile` (`warm_up`) leaves both sweep kernels compiled or loaded: a sweep whose
    batch the lanes do not take must not compile on its first run."""
    from formctl.loop.runner import warm_up

    warm_up()
    assert kernels.sweep_soa_block.signatures
    assert kernels.sweep_block.signatures


def test_the_lanes_share_no_memory():
    """The passes are compiled on the promise that no two arrays of one call overlap
    (`kernels._DistinctArrays`): every field of `Lanes`, scratch rows included, is its own
    allocation, so a call made of distinct fields and distinct rows of them keeps it."""
    lanes = kernels.soa_lanes(B=7, N=3, order=2, R=4, S=2)
    arrays = [
        (name, a)
        for name, field in zip(lanes._fields, lanes, strict=True)
        for a in (field if isinstance(field, tuple) else (field,))
    ]
    assert len(arrays) > len(lanes._fields)  # the scratch tuple is counted row by row
    for i, (name, a) in enumerate(arrays):
        for other, b in arrays[i + 1 :]:
            assert not np.shares_memory(a, b), (name, other)
