"""What the report knows about one folder: `Entry` (any folder), `RunEntry`, `SweepEntry`, and
the verdict of a variant against criteria.

A *variant* here is one variant's group metrics and outcome as
``VariantSummary.model_dump(by_alias=True)``: every `formctl.results.schema.METRICS` key (a
float in the metric's unit, or None when not measured) and every `OUTCOME` key (``diverged``
a bool, ``diverged_at_s`` [s] or None, ``pass`` …), whether it came from ``summary.json`` or
from a row of ``metrics.csv`` / ``points.csv``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import pandas as pd

from formctl.results.schema import DEFAULT_METRIC, JUDGED, RunSummary, SweepSummary, unverified

#: One variant's metrics and outcome: every METRICS and OUTCOME key (see the module docstring).
Variant = dict[str, Any]
#: The metrics the report leads with: the improvement factors, a sweep's best point.
HEADLINE = ("path_deviation_max_m", "formation_error_max_pct")
#: The improvement factors (baseline / adaptive of the `HEADLINE` metrics): name → metric key.
IMPROVEMENT = dict(zip(("path_deviation", "formation_error"), HEADLINE, strict=True))


def variant_verdict(v: Mapping[str, Any] | None, criteria: Mapping[str, Any]) -> str:
    """PASS | FAIL | DIVERGED | UNKNOWN: the `JUDGED` metrics of the steady regime (max formation
    error [%], max path deviation [m]) against ``criteria`` {formation_error_pct,
    path_deviation_m}; UNKNOWN when a value or a criterion is missing."""
    if not v:
        return "UNKNOWN"
    if v.get("diverged"):
        return "DIVERGED"
    passed = []
    for key, crit in JUDGED.items():
        value, limit = v.get(key), criteria.get(crit)
        if value is None or limit is None:
            return "UNKNOWN"
        passed.append(value <= limit)
    return "PASS" if all(passed) else "FAIL"


def ratio(baseline: float | None, adaptive: float | None) -> float | None:
    """baseline / adaptive, or None when either is missing or adaptive is not > 0."""
    if baseline is None or adaptive is None or adaptive <= 0:
        return None
    return baseline / adaptive


@dataclass
class Entry:
    """One folder found under the scanned paths."""

    kind: str  # "run" | "sweep" | "folder" (neither)
    path: Path
    state: str = "complete"  # complete | interrupted | incomplete | unreadable
    reason: str = ""
    created: datetime | None = None
    scenario: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def anchor(self) -> str:
        """A stable HTML id for the entry's section."""
        return re.sub(r"[^A-Za-z0-9]+", "-", f"{self.kind}-{self.name}").strip("-").lower()

    @property
    def name(self) -> str:
        """``<scenario or label>/<folder>`` — how the report names the folder."""
        return f"{self.path.parent.name}/{self.path.name}"


@dataclass
class RunEntry(Entry):
    """A ``formctl run`` / ``formctl drive`` folder. ``summary`` is its validated
    ``summary.json`` (None for an unfinished run); ``variants`` as in the module docstring:
    errors in % of the spacing (``*_pct``) or metres (``*_m``), times in seconds."""

    backend: str = ""
    summary: RunSummary | None = None
    scenario_text: str = ""
    scenario_data: dict[str, Any] = field(default_factory=dict)
    criteria: dict[str, float] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    bounds: list[dict[str, float]] = field(default_factory=list)
    variants: dict[str, Variant] = field(default_factory=dict)
    figures: dict[str, Path] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)

    @property
    def unverified(self) -> str | None:
        """Why the run has no verdict: its metrics were measured on poses that cannot judge
        (odometry alone, `formctl.results.schema.UNVERIFIED`) or lacked (a recording missing
        poses, ``summary.json`` ``unverified``); None when it has one."""
        s = self.summary
        return unverified(s.poses, s.unverified) if s is not None else None

    def verdict(self, variant: str) -> str:
        """PASS | FAIL | DIVERGED | UNKNOWN of one variant against the run's own criteria;
        UNVERIFIED instead of PASS, FAIL or UNKNOWN for a run measured on odometry alone or a
        recording missing poses."""
        verdict = variant_verdict(self.variants.get(variant), self.criteria)
        judged = verdict in ("PASS", "FAIL", "UNKNOWN")
        return "UNVERIFIED" if judged and self.unverified else verdict

    @property
    def main_variant(self) -> str | None:
        """The variant judged by the run's verdict: ``adaptive`` if present."""
        if "adaptive" in self.variants:
            return "adaptive"
        return next(iter(self.variants), None)

    @property
    def overall(self) -> str:
        """The run's verdict: the adaptive variant's, or the state when not complete."""
        if self.state != "complete":
            return self.state.upper()
        main = self.main_variant
        return self.verdict(main) if main else "UNKNOWN"

    def improvement(self) -> dict[str, float | None]:
        """baseline / adaptive of each `IMPROVEMENT` metric (None when a variant is missing or
        diverged, or adaptive's error is 0)."""
        a, b = self.variants.get("adaptive"), self.variants.get("baseline")
        if not a or not b or a["diverged"] or b["diverged"]:
            return dict.fromkeys(IMPROVEMENT)
        return {name: ratio(b[key], a[key]) for name, key in IMPROVEMENT.items()}


@dataclass
class SweepEntry(Entry):
    """A ``formctl sweep`` folder; values from its validated summary.json, else computed from
    points.csv (``computed`` names the fields that were)."""

    label: str = ""
    summary: SweepSummary | None = None
    spec: dict[str, Any] = field(default_factory=dict)
    points: pd.DataFrame | None = None
    params: list[str] = field(default_factory=list)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    seeds: list[Any] = field(default_factory=list)
    metric: str = DEFAULT_METRIC
    criteria: dict[str, float] = field(default_factory=dict)
    n_seeds: int | None = None
    stable_interval: dict[str, Any] | None = None
    pass_interval: dict[str, Any] | None = None
    predicted_bound: dict[str, Any] | None = None
    best: dict[str, Any] | None = None
    plots: dict[str, Path] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    computed: list[str] = field(default_factory=list)
    n_points: int | None = None
    n_diverged: int | None = None
    n_pass: int | None = None

    @property
    def name(self) -> str:
        return f"{self.label}/{self.path.name}"

    def stated(self, key: str) -> bool:
        """Whether summary.json gives ``key`` (possibly as null)."""
        return self.summary is not None and key in self.summary.model_fields_set

    @property
    def overall(self) -> str:
        """PASS when every swept point meets the criteria with adaptation in every seed,
        PARTIAL when some but not all do, FAIL when none does; the state when not complete;
        UNKNOWN without points."""
        if self.state != "complete":
            return self.state.upper()
        if self.n_pass is None:
            return "UNKNOWN"
        if self.n_pass == 0:
            return "FAIL"
        return "PASS" if self.n_points is not None and self.n_pass >= self.n_points else "PARTIAL"
