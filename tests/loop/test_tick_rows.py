"""`TickRows`: the live view's rows of a running loop are the rows timeseries.csv gets — every
column bit for bit when every tick is shown; formation error and path deviation within a
micrometre when one tick in 50 or 500 is (the metric's leader progress catching up in a few
Newton steps, `formctl.kernels.place_robots`), far below the millimetres of the paper's
criteria (5 % of a 0.3 m spacing: 15 mm)."""

from __future__ import annotations

import numpy as np
import pytest

from formctl.experiments.run import variants_of
from formctl.loop.batch import tick_rows
from formctl.loop.recorder import COLUMNS
from formctl.loop.runner import build_batch, recorder, run_loop, simulator
from formctl.scenario import load_scenario


@pytest.mark.parametrize("scenario", [None, "formctl/scenarios/polyline3.yaml"])
@pytest.mark.parametrize("every", [1, 50, 500])
def test_rows_of_the_ticks_shown_are_the_recorded_rows(scenario, every):
    s = load_scenario(scenario, ["time.duration=12", "time.settle=4"])
    names, scenarios = variants_of(s)
    batch = build_batch(scenarios)
    rows, shown, k = tick_rows(batch), {}, [0]

    def observe(t, *tick):
        if k[0] % every == 0:
            shown[k[0]] = rows(t, *tick).copy()
        k[0] += 1

    result = run_loop(batch, simulator(batch), recorder(batch, True), s.time.ticks, on_tick=observe)
    cols = result.timeseries_columns(names)
    B, N = len(names), s.formation.robots
    recorded = np.stack([cols[c].reshape(B, -1, N) for c in COLUMNS], axis=-1)  # (B, T, N, C)
    assert len(shown) == -(-s.time.ticks // every)
    for tick, values in shown.items():
        want = recorded[:, tick]
        if every == 1:
            np.testing.assert_array_equal(values, want)
        else:
            kinematic = [c for c in COLUMNS if c not in ("formation_error", "path_deviation")]
            ix = [COLUMNS.index(c) for c in kinematic]
            np.testing.assert_array_equal(values[..., ix], want[..., ix])
            np.testing.assert_allclose(values, want, rtol=0, atol=1e-6)
