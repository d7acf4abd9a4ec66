"""Verdicts with their spread: one scenario judged over several noise seeds (`formctl run
--seeds N`).

A seed draws the sensor noise (and nothing else: the disturbances and the start are the
scenario's), so a verdict that holds on one seed may not hold on the next. Seeds s, s + 1, …,
s + N − 1 (s the scenario's ``seed``, as `formctl sweep --seeds`) are simulated, each with the
same variants as the run; seed s is the run itself (its folder holds that seed's time series and
figures), the others run in one batch without time series (metrics only). Per variant the
spread says how many seeds passed and diverged and, for each of `SPREAD_METRICS`, the worst value
and the seed that gave it: ``summary.json`` ``seeds`` (`formctl.results.schema.SeedSpread`) and
``seeds.csv`` (one row per seed and variant).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from formctl.errors import InputError
from formctl.loop.runner import Progress, simulate
from formctl.scenario import Scenario

#: The metrics whose worst case over the seeds is reported (the verdict's criteria and the
#: inter-robot distance).
SPREAD_METRICS = (
    "formation_error_max_pct",
    "interdistance_error_max_pct",
    "path_deviation_max_m",
)
#: Most seeds one `formctl run` takes; a sweep (`formctl sweep --seeds`) takes more.
MAX_SEEDS = 1000


def seed_list(seed: int, n: int) -> list[int]:
    """Seeds seed, seed + 1, …, seed + n − 1 (an InputError for n outside 1…`MAX_SEEDS`)."""
    if not 1 <= n <= MAX_SEEDS:
        raise InputError(f"--seeds {n}: give 1 to {MAX_SEEDS} seeds")
    return [seed + i for i in range(n)]


def other_seeds(
    variants: Sequence[Scenario],
    seeds: Sequence[int],
    backend: str = "sim",
    progress: Progress | None = None,
) -> list[list[dict[str, Any]]] | None:
    """Simulate ``variants`` (the run's scenarios, one per variant) under each of ``seeds`` in
    one batch without time series; per seed, the variants' summaries in the given order, or
    None when the simulation was interrupted (a partial seed would judge a shorter run)."""
    if not seeds:
        return []
    batch = [v.model_copy(update={"seed": s}) for s in seeds for v in variants]
    result = simulate(batch, keep=False, progress=progress, backend=backend)
    if result.interrupted:
        return None
    summaries = result.summary()
    k = len(variants)
    return [summaries[i * k : (i + 1) * k] for i in range(len(seeds))]


def spread(
    names: Sequence[str], seeds: Sequence[int], runs: Sequence[Sequence[dict[str, Any]]]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``summary.json`` ``seeds`` and the columns of ``seeds.csv`` from runs[i][j], the summary
    of variant names[j] under seeds[i]. A diverged seed counts as failed; its metrics are left
    out of the worst case (they describe the divergence, not the controller's accuracy) and it is
    counted in ``diverged``."""
    verdicts: dict[str, Any] = {}
    cols: dict[str, list[Any]] = {"seed": [], "variant": []}
    for key in (*SPREAD_METRICS, "diverged", "pass"):
        cols[key] = []
    for j, name in enumerate(names):
        worst: dict[str, dict[str, Any]] = {}
        for key in SPREAD_METRICS:
            values = [
                (float(r[j][key]), s)
                for s, r in zip(seeds, runs, strict=True)
                if r[j].get(key) is not None and not r[j]["diverged"]
            ]
            if values:
                value, seed = max(values, key=lambda vs: vs[0])
                worst[key] = {"value": value, "seed": seed}
        verdicts[name] = {
            "runs": len(seeds),
            "passed": sum(bool(r[j]["pass"]) for r in runs),
            "diverged": sum(bool(r[j]["diverged"]) for r in runs),
            "worst": worst,
        }
    for s, r in zip(seeds, runs, strict=True):
        for j, name in enumerate(names):
            cols["seed"].append(s)
            cols["variant"].append(name)
            for key in SPREAD_METRICS:
                got = r[j].get(key)
                cols[key].append(np.nan if got is None else float(got))
            cols["diverged"].append(bool(r[j]["diverged"]))
            cols["pass"].append(bool(r[j]["pass"]))
    table: dict[str, Any] = dict(cols)
    for key in SPREAD_METRICS:
        table[key] = np.asarray(cols[key], dtype=float)
    return {"seeds": list(seeds), "variants": verdicts}, table
