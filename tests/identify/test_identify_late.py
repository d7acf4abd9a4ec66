"""A drive that missed deadlines is identified from its ticks on time: the velocity over a late
tick (its interval 4.5 periods long, the robots running their commands for all of it) is no
sample of the fixed-period plant, and a box average spreads it to its neighbours, so identify
leaves those samples out, says how many, and recovers the plant as from the same run on time.

The late run is the simulated one with three ticks made late after the fact: every later pose
moved by the rigid motion the robot makes over the extra 3.5 periods at that tick's velocity,
and every later time shifted by them, so each velocity sample but the late ones is unchanged.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.identify.recording import OFF_PERIOD, read_run

from .test_identify import simulate

LATE_TICKS = (300, 700, 1100)
EXTRA = 3.5  # periods a late tick lasts beyond its own


def made_late(folder: Path, out: Path) -> Path:
    """A copy of run ``folder`` whose `LATE_TICKS` each lasted `EXTRA` periods longer."""
    shutil.copytree(folder, out)
    ts = pd.read_csv(out / "timeseries.csv")
    dt = float(np.median(np.diff(np.sort(ts["t"].unique()))))
    t0 = np.sort(ts["t"].unique())
    for k in sorted(LATE_TICKS, reverse=True):  # the times before each tick are still t0's
        later = ts["t"] >= t0[k] - 1e-9
        for _, one in ts[ts["t"] == t0[k - 1]].iterrows():  # each variant's robots
            x, y, psi, v, w = (one[c] for c in ("x", "y", "psi", "v", "omega"))
            turn = EXTRA * dt * w
            dx = EXTRA * dt * v * np.cos(psi + turn / 2)
            dy = EXTRA * dt * v * np.sin(psi + turn / 2)
            rows = later & (ts["robot"] == one["robot"]) & (ts["variant"] == one["variant"])
            px, py = ts.loc[rows, "x"] - x, ts.loc[rows, "y"] - y
            c, s = np.cos(turn), np.sin(turn)
            ts.loc[rows, "x"] = x + dx + c * px - s * py
            ts.loc[rows, "y"] = y + dy + s * px + c * py
            ts.loc[rows, "psi"] = ts.loc[rows, "psi"] + turn
        ts.loc[later, "t"] += EXTRA * dt
    ts.to_csv(out / "timeseries.csv", index=False, float_format="%.12g")
    return out


def identified(folder: Path) -> dict:
    result = CliRunner().invoke(
        app, ["identify", str(folder), "--smooth", "0.1", "--resamples", "20", "--json"]
    )
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    on_time = simulate(tmp_path_factory.mktemp("excite3"), "excite3", duration=30.0)
    return on_time, made_late(on_time, tmp_path_factory.mktemp("late") / "run")


def test_the_late_ticks_are_the_recordings_long_intervals(runs):
    on_time, late = runs
    assert read_run(on_time).late is None and read_run(on_time).kept(5) is None
    rec = read_run(late)
    assert rec.late is not None and np.flatnonzero(rec.late).tolist() == [k - 1 for k in LATE_TICKS]
    kept = rec.kept(5)
    assert kept is not None and kept.sum() == len(kept) - 11 * len(LATE_TICKS)
    assert EXTRA * rec.dt > OFF_PERIOD * rec.dt  # what makes them late


def test_a_run_with_late_ticks_gives_the_plant_of_the_run_on_time(runs):
    on_time, late = map(identified, runs)
    assert "late ticks" not in on_time["notes"]
    assert late["notes"]["late ticks"].startswith(f"{11 * len(LATE_TICKS)} of ")
    assert late["command_delay_s"]["value"] == on_time["command_delay_s"]["value"]
    for name in ("v", "omega"):
        mine, theirs = late["channels"][name], on_time["channels"][name]
        for key in ("actuator_tau", "efficiency"):
            assert mine[key]["value"] == pytest.approx(theirs[key]["value"], rel=0.02), key
        assert mine["r2"] > 0.99 * theirs["r2"]
