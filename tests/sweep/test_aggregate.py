"""formctl.sweep.aggregate: the summary of a sweep without pandas equals the pandas aggregates
the figures and the CLI table read (`formctl.sweep.analysis.per_point` and its helpers), bit
for bit, on rows with everything a sweep produces: diverged seeds (metrics empty), limit cycles,
incomplete points, equal scores, several seeds, a baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formctl.sweep import aggregate
from formctl.sweep import analysis as pandas_way
from formctl.sweep.rows import RowStore

METRIC = "path_deviation_max_m"
SEEDS = 3


def _rows(spec, rng, points):
    """Rows of points × seeds × (adaptive, baseline), as `run_task` returns them."""
    rows = []
    for p in points:
        seeds = range(SEEDS - 1) if p == 5 else range(SEEDS)  # point 5 is incomplete
        for seed in seeds:
            for variant in ("adaptive", "baseline"):
                diverged = bool(rng.random() < 0.2) or p < 3
                value = None if diverged else float(rng.choice([0.004, 0.002, rng.random() / 50]))
                row = {
                    "point": p,
                    "seed": seed,
                    "variant": variant,
                    "controller.mu": spec.grid["controller.mu"][p],
                    "path_deviation_max_m": value,
                    "formation_error_max_pct": None if diverged else float(rng.random() * 9),
                    "theta_residual_omega_rms": None
                    if diverged
                    else float(rng.choice([0.1, 0.5, 1.5, 3.0])),
                    "diverged": diverged,
                    "pass": (not diverged) and value is not None and value < 0.01,
                }
                rows.append(row)
    return rows


def _same(a, b) -> bool:
    return (math.isnan(a) and math.isnan(b)) if isinstance(a, float) and math.isnan(a) else a == b


@pytest.mark.parametrize("seed", range(6))
def test_the_summary_without_pandas_is_the_pandas_one_bit_for_bit(base, spec_of, seed):
    spec = spec_of(base, "mu=logspace(-3,0,12)", seeds=SEEDS)
    rng = np.random.default_rng(seed)
    store = RowStore()
    rows = _rows(spec, rng, [p for p in range(12) if p != 7])  # point 7 not finished
    for k in range(0, len(rows), 10):  # in batches, as the sweep adds them
        store.add(k, rows[k : k + 10], spec.params)
    metrics = pandas_way.shown_metrics(METRIC)
    names = [*pandas_way.AGGREGATED, *metrics]

    agg = pandas_way.per_point(store.frame("adaptive", names), spec, "adaptive", METRIC)
    stats = aggregate.point_stats(store.arrays("adaptive", names), {}, SEEDS, metrics)
    stats.values = pandas_way.swept_columns(spec, stats.point)

    assert stats.point.tolist() == agg["point"].tolist()
    assert stats.diverged.tolist() == agg["diverged"].tolist()
    assert stats.limit_cycle.tolist() == agg["limit_cycle"].tolist()
    assert stats.passed.tolist() == agg["pass"].tolist()
    for m in metrics:
        ours, theirs = stats.mean[m].tolist(), agg[f"{m}_mean"].tolist()
        assert all(_same(a, b) for a, b in zip(ours, theirs, strict=True)), m
    param = "controller.mu"
    for by in ("stable", "pass"):
        assert aggregate.interval(stats, param, METRIC, by) == pandas_way.interval(
            agg, param, METRIC, by
        )
    assert aggregate.best(stats, METRIC) == pandas_way.best_point(agg, METRIC)
    stable = pandas_way.interval(agg, param, METRIC, "stable")
    assert aggregate.grid_edges(stats, param, stable) == pandas_way.grid_edges(agg, param, stable)


def test_no_rows_no_points():
    stats = aggregate.point_stats({"point": np.zeros(0)}, {}, 1, [METRIC])
    assert len(stats) == 0 and aggregate.best(stats, METRIC) is None


def _stats(mean, passed, diverged):
    n = len(mean)
    return aggregate.PointStats(
        point=np.arange(n),
        values={"controller.mu": [0.01 * (i + 1) for i in range(n)]},
        runs=np.full(n, 3),
        diverged=np.asarray(diverged, bool),
        limit_cycle=np.zeros(n, bool),
        passed=np.asarray(passed, bool),
        mean={METRIC: np.asarray(mean, float)},
    )


def test_the_best_point_is_one_that_passes_on_every_seed():
    # Point 1 has the lowest mean but fails on a seed; point 2 passes on all of them.
    stats = _stats([0.004, 0.002, 0.003, 0.001], [False, False, True, False], [0, 0, 0, 1])
    assert aggregate.best(stats, METRIC) == 1
    assert aggregate.recommended(stats, METRIC) == 2
    # When no point passes, the lowest non-diverged mean.
    none = _stats([0.004, 0.002, 0.003, 0.001], [False] * 4, [0, 0, 0, 1])
    assert aggregate.recommended(none, METRIC) == 1
