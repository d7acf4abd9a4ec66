"""A run folder read back for export: the summary, the scenario and the time series per variant.

``timeseries.csv`` is long-form: one row per tick per robot per variant, the variants one after
the other, each with its own clock restarting at t = 0 (a diverged variant stops early). Here it
becomes one `VariantSeries` per variant: times (T,) [s] and values (T, N, C) in the recorder's
column order (`formctl.loop.recorder.COLUMNS`), so writers index channels by name and never by
row arithmetic.

A folder is checked against itself before any writer sees it: ``timeseries.csv`` ends with a
newline (else it was cut), holds rows, every t finite and within `MAX_T_S`, ticks strictly
increasing; its variants are those ``summary.json`` lists, in that order, each with the
scenario's robots and the ticks the summary claims (fewer only for a diverged variant), within
the scenario's duration; ``summary.json`` is at most `MAX_SUMMARY_BYTES`. Any difference is one
line naming the file (`InputError`, exit 2).

The wall-clock time of t = 0 (`RunData.epoch0`) is read from the folder, never from the clock,
so an export of one folder is the same bytes every time: a drive's ``epoch`` column (the Unix
time of each tick), else the start ``summary.json`` records (``provenance.started``, else
``created``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from pydantic import ValidationError

from formctl.errors import InputError
from formctl.loop.columns import COLUMNS
from formctl.results import provenance
from formctl.results.schema import RunSummary
from formctl.results.store import INCOMPLETE, SUMMARY
from formctl.scenario import Scenario, load_scenario

Array = NDArray[Any]  # float arrays; shapes are in the docstrings
TIMESERIES = "timeseries.csv"


@dataclass(frozen=True)
class VariantSeries:
    """One variant's time series: t (T,) [s], values (T, N, C) in `COLUMNS` order."""

    name: str
    t: Array
    values: Array

    @property
    def robots(self) -> int:
        return int(self.values.shape[1])

    def channel(self, name: str) -> Array:
        """(T, N) values of one column of ``timeseries.csv``."""
        return self.values[:, :, COLUMNS.index(name)]


@dataclass(frozen=True)
class RunData:
    """A run folder read back: where it is, its summary, scenario and variants in file order;
    epoch0: the Unix time [s] of t = 0 (None: the folder records no start)."""

    folder: Path
    summary: RunSummary
    scenario: Scenario
    variants: tuple[VariantSeries, ...]
    epoch0: float | None = None

    @property
    def robots(self) -> int:
        return self.variants[0].robots if self.variants else self.scenario.formation.robots


#: Bytes of a ``summary.json`` read back (one is a few KB; a drive's with its robots' logs
#: tens of KB).
MAX_SUMMARY_BYTES = 16 * 2**20
#: Largest |t| of a run's tick [s]: far beyond a scenario's longest duration (6 h), far short
#: of what overflows a writer's nanoseconds (9.2e9 s in int64).
MAX_T_S = 1e7
#: Latest Unix time of a run's start [s] (year 2255): its ticks' nanoseconds stay within int64.
MAX_EPOCH_S = 9e9


def _epoch0(ts: pd.DataFrame, summary: RunSummary, folder: Path) -> float | None:
    """The Unix time [s] of t = 0 of the run in ``folder``: the first tick's ``epoch`` − t (a
    drive), else the start in ``summary.json``; an `InputError` when it is not a time in
    1970…`MAX_EPOCH_S`."""
    where = folder / SUMMARY
    if "epoch" in ts.columns:
        value = pd.to_numeric(ts["epoch"].iloc[:1], errors="coerce").iloc[0] - ts["t"].iloc[0]
        what = f"{folder / TIMESERIES}: line 2: epoch"
    else:
        started = summary.provenance.started if summary.provenance is not None else None
        stamp, field = (started, "provenance.started") if started else (summary.created, "created")
        if not stamp:
            return None
        what = f"{where}: {field} {stamp!r}"
        try:
            value = provenance.epoch(stamp)
        except ValueError:
            raise InputError(f"{what} is not an ISO 8601 time") from None
    value = float(value)
    if not (np.isfinite(value) and 0 <= value <= MAX_EPOCH_S):
        raise InputError(f"{what}: the start {value:g} s is not a Unix time of a run")
    return value


def _variants(ts: pd.DataFrame, where: Path) -> tuple[VariantSeries, ...]:
    if "epoch" in ts.columns:  # drive: the Unix time of each tick, a column after t
        ts = ts.drop(columns="epoch")
    expected = ["t", "variant", "robot", *COLUMNS]
    if list(ts.columns) != expected:
        raise InputError(
            f"{where}: not a formctl time series (columns differ from {expected[:4]}…)"
        )
    if ts.empty:
        raise InputError(f"{where}: no rows (a header alone)")
    for c in ("t", "variant", "robot"):
        if ts[c].isna().any():
            line = int(np.flatnonzero(ts[c].isna().to_numpy())[0]) + 2
            raise InputError(f"{where}: line {line}: {c} is empty")
    for c in ("t", "robot"):
        if not pd.api.types.is_numeric_dtype(ts[c]):
            raise InputError(f"{where}: column {c} holds text, not numbers")
    t_all = ts["t"].to_numpy(float)
    bad = ~np.isfinite(t_all) | (np.abs(t_all) > MAX_T_S)
    if bad.any():
        line = int(np.flatnonzero(bad)[0]) + 2
        raise InputError(f"{where}: line {line}: t = {t_all[bad][0]:g} is not a time of a run")
    out = []
    names = ts["variant"].astype(str)
    for name in map(str, names.unique()):  # file order, first appearance
        d = ts[names == name].sort_values(["t", "robot"], kind="stable")
        robots = int(d["robot"].nunique())
        if robots == 0 or len(d) % robots:
            raise InputError(f"{where}: variant {name!r} has ragged ticks")
        values = d[list(COLUMNS)].to_numpy(float).reshape(-1, robots, len(COLUMNS))
        t = d["t"].to_numpy(float).reshape(-1, robots)
        if not np.allclose(t, t[:, :1]) or not np.array_equal(
            d["robot"].to_numpy().reshape(-1, robots)[0], np.arange(robots)
        ):
            raise InputError(f"{where}: variant {name!r}: robots 0…{robots - 1} not on one clock")
        if len(t) > 1 and not (np.diff(t[:, 0]) > 0).all():
            raise InputError(f"{where}: variant {name!r}: two ticks at one time")
        out.append(VariantSeries(name, t[:, 0].copy(), values))
    return tuple(out)


def _agrees(data: RunData, where: Path) -> None:
    """What ``summary.json`` and ``scenario.yaml`` claim (variants, ticks, robots, duration)
    against what ``timeseries.csv`` holds; an `InputError` naming the first difference."""
    s, sc = data.summary, data.scenario
    claimed, held = list(s.variants), [v.name for v in data.variants]
    if claimed != held:
        raise InputError(
            f"{where}: holds variant(s) {', '.join(held) or 'none'}; summary.json claims "
            f"{', '.join(claimed) or 'none'} (truncated or edited?)"
        )
    dt = sc.time.dt
    for v in data.variants:
        if v.robots != sc.formation.robots:
            raise InputError(
                f"{where}: variant {v.name!r} holds {v.robots} robots; scenario.yaml has "
                f"{sc.formation.robots}"
            )
        ticks, diverged = len(v.t), bool(getattr(s.variants[v.name], "diverged", False))
        if s.ticks is not None and (ticks > s.ticks or (ticks < s.ticks and not diverged)):
            raise InputError(
                f"{where}: variant {v.name!r} holds {ticks} ticks; summary.json claims "
                f"{s.ticks} (truncated or edited?)"
            )
        first, last = float(v.t[0]), float(v.t[-1])
        if not (-dt <= first and last <= sc.time.duration + dt):
            raise InputError(
                f"{where}: variant {v.name!r}: t from {first:g} to {last:g} s, outside "
                f"the scenario's 0…{sc.time.duration:g} s"
            )


def read_run(folder: str | Path) -> RunData:
    """Read a complete run folder (`formctl run`, `drive` or `evaluate`); an `InputError` with
    one line when it is not one."""
    path = Path(folder)
    if not path.is_dir():
        raise InputError(f"{path}: no such run folder")
    if (path / INCOMPLETE).exists():
        raise InputError(f"{path}: the run folder is marked INCOMPLETE")
    for name in (SUMMARY, TIMESERIES, "scenario.yaml"):
        if not (path / name).is_file():
            raise InputError(f"{path}: not a run folder (no {name})")
    size = (path / SUMMARY).stat().st_size
    if size > MAX_SUMMARY_BYTES:
        raise InputError(f"{path / SUMMARY}: {size:,} bytes, more than {MAX_SUMMARY_BYTES:,}")
    try:
        summary = RunSummary.model_validate(json.loads((path / SUMMARY).read_bytes()))
    except RecursionError:
        raise InputError(f"{path / SUMMARY}: unreadable: nested too deep") from None
    except (ValueError, ValidationError) as exc:
        reason = str(exc).splitlines()[0]
        raise InputError(f"{path / SUMMARY}: unreadable: {reason}") from None
    scenario = load_scenario(path / "scenario.yaml")
    where = path / TIMESERIES
    with open(where, "rb") as f:
        if f.seek(0, 2) and (f.seek(-1, 2), f.read(1))[1] != b"\n":
            raise InputError(f"{where}: truncated (its last line ends without a newline)")
    try:
        ts = pd.read_csv(where)
    except pd.errors.EmptyDataError:
        raise InputError(f"{where}: empty (not even a header)") from None
    except (ValueError, OSError) as exc:
        reason = " ".join(str(exc).split())[:300]
        raise InputError(f"{where}: unreadable: {reason}") from None
    variants = _variants(ts, where)  # t checked first: the epoch column's start uses it
    data = RunData(path, summary, scenario, variants, _epoch0(ts, summary, path))
    _agrees(data, where)
    return data
