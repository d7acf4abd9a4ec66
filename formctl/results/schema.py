"""The results format: the metric table and what a run's and a sweep's ``summary.json`` hold.

This module owns two facts that every other part of formctl reads:

* `METRICS`, one row per group metric of a variant (key, label, unit, criterion, which lower is
  better), defined with the facts around it in `formctl.results.metrics` and re-exported here:
  the CLI's comparison table, the report, the sweep analysis and the figures all take their
  names, labels, units and criteria from it; the summary models below grow a field for each
  row by themselves.
* `RunSummary` and `SweepSummary`, the pydantic models of ``summary.json``. The writers build
  their document through them (so a writer cannot drift from the readers) and the report reads
  it back through them. Reading ignores unknown keys (``extra="ignore"``), so folders written by
  earlier or later versions still load; a document that does not validate is reported as
  unreadable with pydantic's reason.

JSON is standard JSON: `jsonable` turns numpy values into Python ones and NaN or ±inf into
``null`` (a missing measurement), so every file parses in any JSON reader.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

#: The metric table, re-exported: `formctl.results.metrics` defines it.
from formctl.results.metrics import (
    BRIEF,
    BY_KEY,
    DEFAULT_METRIC,
    JUDGED,
    METRICS,
    OUTCOME,
    POSES,
    RUN_FIGURES,
    TABLE,
    UNVERIFIED,
    Better,
    Metric,
    default_criteria,
    metric,
    unverified,
)

# --------------------------------------------------------------------------------------------
# JSON


def jsonable(obj: Any) -> Any:
    """JSON-ready: numpy scalars and arrays → Python, NaN/±inf → None, tuples → lists,
    mapping keys → str, recursively. The one sanitiser of every JSON file formctl writes."""
    t = type(obj)
    if t is float:  # the cells of a sweep's ledger, a million of them: the common cases first
        return obj if math.isfinite(obj) else None
    if t is int or t is str or t is bool or obj is None:
        return obj
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():  # a ledger row: its plain cells without another call each
            tv = type(v)
            if tv is float:
                v = v if math.isfinite(v) else None
            elif not (tv is int or tv is str or tv is bool or v is None):
                v = jsonable(v)
            out[k if type(k) is str else str(k)] = v
        return out
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, BaseModel):
        return jsonable(obj.model_dump(by_alias=True))
    if hasattr(obj, "tolist") and not isinstance(obj, str | bytes):
        return jsonable(obj.tolist())  # numpy arrays and scalars
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# --------------------------------------------------------------------------------------------
# summary.json of a run


class _Doc(BaseModel):
    model_config = ConfigDict(extra="ignore", populate_by_name=True)


class _Outcome(_Doc):
    steady_ticks: int | None = None
    diverged: bool = False
    diverged_at_s: float | None = None
    formation_pass: bool | None = None
    path_pass: bool | None = None
    passed: bool | None = Field(None, alias="pass")


#: One variant's group metrics and verdict: every `METRICS` key (None: not measured), then
#: `OUTCOME`. Built from the table, so a new metric row is a new field.
VariantSummary: type[_Doc] = create_model(  # type: ignore[call-overload]
    "VariantSummary",
    __base__=_Doc,
    **{m.key: (float | None, None) for m in METRICS},
    **{k: (v.annotation, v) for k, v in _Outcome.model_fields.items()},
)


class GitState(_Doc):
    commit: str | None = None
    dirty: bool | None = None


class Provenance(_Doc):
    """What produced a result (`formctl.results.provenance.collect` fills it): formctl's
    version, the git commit and dirty flag of a checkout (None for an installed package), the
    same of the repository holding the scenario file (``scenario_git``; None outside one), Python
    and library versions, the command line, host and platform, start and end as ISO 8601 local
    times with their UTC offset (``finished`` is null in a sweep.yaml, written first)."""

    formctl: str | None = None
    git: GitState | None = None
    scenario_git: GitState | None = None
    python: str | None = None
    libraries: dict[str, str | None] = Field(default_factory=dict)
    command: str | None = None
    host: str | None = None
    platform: str | None = None
    started: str | None = None
    finished: str | None = None


class RunParameters(_Doc):
    """A run's key parameters in ``summary.json`` (`formctl.experiments.run.parameters` fills
    them from the scenario; the report shows and compares them). Units: s, m, m/s, rad; A in
    1/s. A file written before a field existed reads as None there."""

    mu: float | None = None
    ki: float | None = None  # 1/s², the integral law's gain
    A: list[list[float]] | None = None
    dt: float | None = None
    duration: float | None = None
    settle: float | None = None
    robots: int | None = None
    formation: str | None = None
    spacing: float | None = None
    trajectory: str | None = None
    speed: float | None = None
    differentiator: str | None = None
    tau: float | None = None
    disturbance_scale: float | None = None
    noise_xy: float | None = None
    noise_psi: float | None = None
    seed: int | None = None

    def given(self) -> dict[str, Any]:
        """The parameters the file gave, by name, in its order."""
        return self.model_dump(exclude_unset=True)


class SeedWorst(_Doc):
    value: float
    seed: int


class SeedVerdict(_Doc):
    """One variant over the seeds of `formctl run --seeds`: how many ran, passed and diverged,
    and per metric the worst value over the seeds that did not diverge and its seed."""

    runs: int
    passed: int
    diverged: int
    worst: dict[str, SeedWorst] = Field(default_factory=dict)


class SeedSpread(_Doc):
    """``summary.json`` ``seeds`` (`formctl.experiments.seeds`)."""

    seeds: list[int]
    variants: dict[str, SeedVerdict]


class RunSummary(_Doc):
    """``summary.json`` of a `formctl run` or `formctl drive` folder."""

    formctl: str | None = None
    run_dir: str | None = None
    scenario: str | None = None
    description: str | None = None
    name: str | None = Field(None, description="run --name: the run's own name")
    tags: list[str] | None = Field(None, description="run --tag: the run's tags, in order given")
    note: str | None = Field(None, description="run --note: a free-text note")
    created: str | None = None
    backend: str | None = None
    poses: str | None = Field(None, description="what the metrics were measured on: POSES")
    truth: str | None = Field(None, description="drive: the ground-truth source (--truth)")
    recording: dict[str, Any] | None = Field(
        None, description="evaluate: the recording's file, format, mapping and t0"
    )
    coverage: dict[str, Any] | None = Field(
        None, description="evaluate: per robot the steady ticks with a pose and the long gaps"
    )
    unverified: str | None = Field(None, description="why the verdict is UNVERIFIED")
    status: Literal["complete", "interrupted", "failed"] = "complete"
    ticks: int | None = None
    ticks_planned: int | None = None
    criteria: dict[str, float] | None = None
    parameters: RunParameters = Field(default_factory=RunParameters)
    disturbance_bounds: list[dict[str, float]] = Field(default_factory=list)
    variants: dict[str, VariantSummary]
    robots: dict[str, Any] | None = Field(None, description="drive: ticks, deadlines, links")
    error: list[str] | None = Field(None, description="drive: why the run failed")
    signal: str | None = Field(None, description="drive: the signal that stopped it")
    seeds: SeedSpread | None = Field(None, description="run --seeds: the verdict's spread")
    provenance: Provenance | None = None

    def document(self) -> dict[str, Any]:
        """The JSON object to write: the fields that were given, in order, standard JSON."""
        return jsonable(self.model_dump(by_alias=True, exclude_unset=True))


# --------------------------------------------------------------------------------------------
# summary.json of a sweep


class SweepSummary(_Doc):
    """``summary.json`` of a `formctl sweep` folder."""

    formctl: str | None = None
    sweep_dir: str | None = None
    scenario: str | None = None
    name: str | None = Field(None, description="sweep --name: the sweep's own name")
    tags: list[str] | None = Field(None, description="sweep --tag: its tags, in order given")
    note: str | None = Field(None, description="sweep --note: a free-text note")
    created: str | None = None
    status: Literal["complete", "interrupted", "failed"] = "complete"
    params: list[str] = Field(default_factory=list)
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    points: int | None = None
    seeds: int | list[Any] | None = Field(None, description="how many, or the list of seeds")
    baseline: bool | None = None
    fingerprint: str | None = None
    runs_done: int | None = None
    runs_total: int | None = None
    variant: str | None = None
    diverged: int | None = None
    limit_cycles: int | None = Field(None, description="points in a limit cycle, not diverged")
    regimes: dict[str, int] | None = Field(
        None, description="points per class: stable, noise_driven, limit_cycle, diverged"
    )
    point_regimes: list[str] | None = Field(
        None, description="each finished point's class (its worst seed's), in point order"
    )
    metric: str = DEFAULT_METRIC
    criteria: dict[str, float] | None = None
    stable_interval: dict[str, Any] | None = None
    stable_at_grid_edge: dict[str, bool] | None = None
    pass_interval: dict[str, Any] | None = None
    predicted_bound: dict[str, Any] | None = None
    best: dict[str, Any] | None = None
    edge: dict[str, Any] | None = Field(
        None, description="edge search: param, start values, criterion, rtol (formctl.sweep.edge)"
    )
    edges: list[dict[str, Any]] | None = Field(
        None, description="per point: its edges with their brackets, runs, predicted bound"
    )
    plots: list[str] = Field(default_factory=list)
    error: str | None = None
    provenance: Provenance | None = None

    def document(self) -> dict[str, Any]:
        """The JSON object to write: the fields that were given, in order, standard JSON."""
        return jsonable(self.model_dump(by_alias=True, exclude_unset=True))


__all__ = [
    "BRIEF",
    "BY_KEY",
    "Better",
    "DEFAULT_METRIC",
    "GitState",
    "JUDGED",
    "METRICS",
    "Metric",
    "OUTCOME",
    "POSES",
    "Provenance",
    "RUN_FIGURES",
    "RunParameters",
    "RunSummary",
    "SeedSpread",
    "SeedVerdict",
    "SeedWorst",
    "SweepSummary",
    "TABLE",
    "UNVERIFIED",
    "VariantSummary",
    "default_criteria",
    "jsonable",
    "metric",
    "unverified",
]
