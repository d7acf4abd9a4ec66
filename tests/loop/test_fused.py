"""formctl.loop: the per-tick loop (`runner.run_loop`) and the fused one (`fused.run_fused`)
give the same numbers, and a batch of variants equals the variants run one by one."""

from pathlib import Path

from formctl.experiments.run import variants_of
from formctl.loop.runner import build_batch, recorder, run_loop, simulate, simulator
from formctl.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "formctl" / "scenarios"


def test_per_tick_loop_and_fused_loop_agree_bit_for_bit():
    s = load_scenario(SCENARIOS / "column3.yaml", ["time.duration=4", "time.settle=1"])
    names, scen = variants_of(s)
    fused = simulate(scen).timeseries(names)
    batch = build_batch(scen)
    sim = simulator(batch)
    ticked = run_loop(batch, sim, recorder(batch, True, sim.block), s.time.ticks)
    assert fused.equals(ticked.timeseries(names))


def test_batch_of_variants_equals_separate_runs():
    s = load_scenario(SCENARIOS / "column3.yaml", ["time.duration=4", "time.settle=1"])
    mus = [0.03, 0.05, 0.2]
    scen = [
        s.model_copy(update={"controller": s.controller.model_copy(update={"mu": m})}) for m in mus
    ]
    together = simulate(scen, keep=False).summary()
    for sc, row in zip(scen, together, strict=True):
        alone = simulate([sc], keep=False).summary()[0]
        assert alone == row


def test_metrics_accumulated_in_the_loop_equal_the_recorded_ones():
    """A sweep (no time series) accumulates metrics inside the compiled loop; a run records
    every tick and evaluates blocks. Same scenarios, same numbers to the last bit — including a
    variant that diverges (μ far below the discrete bound) and a run shorter than a block."""
    s = load_scenario(SCENARIOS / "column3.yaml", ["time.duration=4", "time.settle=1"])
    scen = [
        s.model_copy(update={"controller": s.controller.model_copy(update={"mu": m})})
        for m in (0.0002, 0.05, 0.5)
    ]
    lean = simulate(scen, keep=False)
    assert lean.recorder.buf.size == 0  # nothing recorded
    assert lean.summary() == simulate(scen, keep=True).summary()
    assert lean.summary()[0]["diverged"] and not lean.summary()[1]["diverged"]
    early = load_scenario(SCENARIOS / "column3.yaml", ["time.duration=0.5", "time.settle=0.4"])
    assert simulate([early], keep=False).summary() == simulate([early], keep=True).summary()
