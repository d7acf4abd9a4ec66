"""The index as data: `formctl report --json` prints `index_json` of the scanned entries.

Each run row carries the `formctl.results.schema.BRIEF` metrics of every variant (and whether
and when it diverged), its verdicts, criteria, key parameters and improvement factors; each
sweep row its counts, intervals and best point. Standard JSON (`jsonable`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import formctl
from formctl.errors import InputError
from formctl.report.read.entries import Entry, RunEntry, SweepEntry
from formctl.results.schema import BRIEF, jsonable

#: The variant fields of a run row: the brief metrics, then whether and when it diverged.
INDEX_KEYS = (*(m.key for m in BRIEF), "diverged", "diverged_at_s")


def key_params(e: RunEntry) -> dict[str, Any]:
    """μ [s], diag A [1/s], dt [s], worst |m_v| [m/s] and |m_ω| [rad/s] over the robots, scale."""
    p = e.params
    A = p.get("A")
    diag = None
    if isinstance(A, list) and len(A) == 3 and all(isinstance(r, list) for r in A):
        diag = [A[i][i] for i in range(3)]
    elif isinstance(A, list):
        diag = A
    return {
        "mu": p.get("mu"),
        "A_diag": diag,
        "dt": p.get("dt"),
        "m_v_max": max((b.get("m_v_max", 0.0) for b in e.bounds), default=None),
        "m_omega_max": max((b.get("m_omega_max", 0.0) for b in e.bounds), default=None),
        "disturbance_scale": p.get("disturbance_scale"),
        "seed": p.get("seed"),
    }


def _run_json(e: RunEntry) -> dict[str, Any]:
    return {
        "backend": e.backend or None,
        "verdict": e.overall,
        "verdicts": {n: e.verdict(n) for n in e.variants},
        "criteria": e.criteria,
        "parameters": key_params(e),
        "metrics": {n: {k: v[k] for k in INDEX_KEYS} for n, v in e.variants.items()},
        "improvement": e.improvement(),
        "figures": sorted(e.figures),
    }


def _sweep_json(e: SweepEntry) -> dict[str, Any]:
    return {
        "label": e.label,
        "verdict": e.overall,
        "params": e.params,
        "grid": e.grid,
        "seeds": e.seeds,
        "n_seeds": e.n_seeds,
        "points": e.n_points,
        "points_passing": e.n_pass,
        "diverged": e.n_diverged,
        "metric": e.metric,
        "criteria": e.criteria,
        "stable_interval": e.stable_interval,
        "pass_interval": e.pass_interval,
        "predicted_bound": e.predicted_bound,
        "best": e.best,
        "plots": sorted(e.plots),
        "computed": e.computed,
    }


def entry_json(e: Entry) -> dict[str, Any]:
    """One index row as JSON."""
    doc: dict[str, Any] = {
        "kind": e.kind,
        "path": str(e.path),
        "name": e.name,
        "scenario": e.scenario,
        "created": e.created.isoformat(timespec="seconds") if e.created else None,
        "state": e.state,
        "reason": e.reason or None,
    }
    if isinstance(e, RunEntry):
        doc.update(_run_json(e))
    elif isinstance(e, SweepEntry):
        doc.update(_sweep_json(e))
    doc["notes"] = e.notes
    return jsonable(doc)


#: The reproducible-builds convention's variable: whole seconds since 1970-01-01 UTC, the time a
#: report then says it was generated, so that a report rebuilt from unchanged folders is the same
#: bytes.
SOURCE_DATE_EPOCH = "SOURCE_DATE_EPOCH"


def generated_at() -> datetime:
    """When this report is generated: now (local time), or the UTC time that
    ``SOURCE_DATE_EPOCH`` gives; an `InputError` names a value that is not whole seconds."""
    raw = os.environ.get(SOURCE_DATE_EPOCH)
    if raw is None or not raw.strip():
        return datetime.now()
    try:
        return datetime.fromtimestamp(int(raw), UTC)
    except (ValueError, OverflowError, OSError):
        raise InputError(
            f"{SOURCE_DATE_EPOCH}={raw!r}: not a time in whole seconds since 1970-01-01 UTC"
        ) from None


def index_json(
    entries: Sequence[Entry], roots: Sequence[Path], generated: datetime
) -> dict[str, Any]:
    """The whole index: ``{formctl, generated, roots, counts, entries: [newest first]}``,
    ``generated`` the time of `generated_at`."""
    counts: dict[str, int] = {}
    for e in entries:
        counts[e.kind] = counts.get(e.kind, 0) + 1
        counts[e.state] = counts.get(e.state, 0) + 1
    return {
        "formctl": formctl.__version__,
        "generated": generated.isoformat(timespec="seconds"),
        "roots": [str(r) for r in roots],
        "counts": counts,
        "entries": [entry_json(e) for e in entries],
    }
