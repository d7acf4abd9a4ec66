"""`drive_experiment`, the library entry point of `formctl drive`, called directly against the
emulated e-pucks on loopback, in-process: the results folder, the stop flag, the typed errors.

Stops are driven by the test's own stop flag, which the loop reads once at the top of every
tick, so tick counts are exact, never a matter of timing.
"""

from __future__ import annotations

import itertools
import json
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from formctl.backends.epuck.emulator import Emulator, Fault
from formctl.backends.epuck.link import LinkError
from formctl.disturbance import Disturbance
from formctl.errors import InputError, RunError
from formctl.experiments.drive import DriveOutcome, check_mu, drive_experiment, robot_ports
from formctl.loop.runner import build_batch
from formctl.scenario import DriveConfig, Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "formctl" / "scenarios" / "epuck3.yaml"


def epuck3(*sets: str) -> Scenario:
    return load_scenario(SCENARIO, list(sets))


def emulator_for(s: Scenario, faults=()) -> Emulator:
    """The emulated robots of ``s``: its start poses and disturbances."""
    n = s.formation.robots
    dist = Disturbance.build([s.disturbance], n)
    return Emulator(
        n,
        poses=build_batch([s]).initial[0],
        disturbance=lambda t: dist(np.asarray(t))[0],
        faults=list(faults),
    )


def stop_after(ticks: int, reason: str = "SIGINT"):
    """A ``stopping`` whose flag rises at the top of tick ``ticks`` (it is read once a tick)."""
    calls = itertools.count()
    raised: list[str] = []

    def flag() -> str | None:
        if not raised and next(calls) >= ticks:
            raised.append(reason)
        return raised[0] if raised else None

    return lambda: nullcontext(flag)


def drive(s: Scenario, emu: Emulator, root: Path, **kw) -> DriveOutcome:
    return drive_experiment(s, s.drive, emu.urls, root, plots=False, **kw)


@pytest.mark.realtime
def test_a_drive_writes_the_run_folder_and_stops_the_robots(tmp_path, stopped):
    s = epuck3()
    notes: list[str] = []
    announced: list[tuple[float, str]] = []
    with emulator_for(s) as emu:
        outcome = drive(
            s,
            emu,
            tmp_path,
            duration=1.0,
            notice=notes.append,
            announce=lambda sc, cfg: announced.append((sc.time.duration, cfg.poses)),
        )
        assert stopped(emu)
    assert announced == [(1.0, "odom")]
    assert "settle time cut to 0.5 s to fit the 1 s run" in notes
    assert outcome.failure is None and not outcome.interrupted and outcome.signal is None
    assert outcome.ticks == 20  # 1 s at 20 Hz
    assert outcome.folder is not None and outcome.folder.parent == tmp_path / "epuck3"
    summary = json.loads((outcome.folder / "summary.json").read_text())
    assert summary == json.loads(json.dumps(outcome.summary))
    assert summary["backend"] == "robots" and summary["status"] == "complete"
    assert summary["ticks"] == summary["ticks_planned"] == 20
    assert summary["robots"]["ticks"] == outcome.robots["ticks"] == 20
    assert len(pd.read_csv(outcome.folder / "link.csv")) == 20 * 3
    assert len(pd.read_csv(outcome.folder / "timeseries.csv")) == 20 * 3
    assert not (outcome.folder / "INCOMPLETE").exists()


@pytest.mark.realtime
def test_the_stop_flag_ends_the_drive_after_exactly_the_ticks_it_allowed(tmp_path, stopped):
    s = epuck3()
    progress: list[tuple[int, int]] = []
    with emulator_for(s) as emu:
        outcome = drive(
            s,
            emu,
            tmp_path,
            duration=20.0,
            stopping=stop_after(12, "SIGTERM"),
            progress=lambda k, total, missed: progress.append((k, total)),
        )
        assert stopped(emu)
    assert outcome.ticks == 12 and outcome.interrupted and outcome.signal == "SIGTERM"
    assert outcome.failure is None
    assert progress == [(k, 400) for k in (4, 8, 12)]  # every 400 // 100 ticks
    assert outcome.folder is not None
    summary = json.loads((outcome.folder / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGTERM"
    assert summary["ticks"] == 12 and summary["ticks_planned"] == 400
    assert len(pd.read_csv(outcome.folder / "link.csv")) == 12 * 3
    assert (outcome.folder / "INCOMPLETE").exists()


def test_a_stop_before_the_first_tick_records_nothing(tmp_path, stopped):
    s = epuck3()
    with emulator_for(s) as emu:
        outcome = drive(s, emu, tmp_path, duration=2.0, stopping=stop_after(0))
        assert stopped(emu)
    assert outcome.folder is None and outcome.summary is None and outcome.ticks == 0
    assert outcome.interrupted and outcome.signal == "SIGINT"
    assert not (tmp_path / "epuck3").exists()


@pytest.mark.realtime
def test_a_link_failure_is_written_then_returned(tmp_path, stopped):
    s = epuck3()
    with emulator_for(s, faults=[Fault("silence", robot=1, after=20)]) as emu:
        outcome = drive(s, emu, tmp_path, duration=5.0)
        assert stopped(emu)
    assert isinstance(outcome.failure, LinkError) and not outcome.interrupted
    assert "3 timeouts, 0 corrupt" in outcome.failure.problems[0]
    assert 0 < outcome.ticks < 100 and outcome.folder is not None
    summary = json.loads((outcome.folder / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["error"] == outcome.failure.problems
    assert (outcome.folder / "INCOMPLETE").exists()


def test_no_robot_answering_raises_and_records_nothing(tmp_path):
    s = epuck3("formation.robots=1", "robots=[{}]", "disturbance.robots=[]")
    with (
        Emulator(1, faults=[Fault("silence")]) as emu,
        pytest.raises(RunError, match="selector at 8"),
    ):
        drive(s, emu, tmp_path, duration=1.0)
    assert not (tmp_path / "epuck3").exists()


def test_bad_input_is_an_input_error_before_any_port_opens(tmp_path):
    s = epuck3()
    unused = ["socket://127.0.0.1:9"] * 3  # nothing listens there: no port may be opened
    with pytest.raises(InputError, match="2 --port for 3 robots"):
        drive_experiment(s, s.drive, unused[:2], tmp_path)
    with pytest.raises(InputError, match=r"--rate 500: expected a rate in \(0, 200\] Hz"):
        drive_experiment(s, s.drive, unused, tmp_path, rate=500)
    with pytest.raises(InputError, match="'bogus'"):
        drive_experiment(s, DriveConfig(poses="bogus"), unused, tmp_path)
    with pytest.raises(InputError) as exc:
        robot_ports(load_scenario(None, []), None)
    assert exc.value.problems[0].startswith("robot 0 has no port")
    assert not (tmp_path / "epuck3").exists()


def test_the_mu_warning_counts_the_outer_loop_through_the_camera_delay():
    """epuck3-real with 0.2 s of camera delay (5 ticks with the link's one): the contour alone
    is stable from μ = 0.204, with the heading loop through F only from 0.408 (measured 0.429:
    docs/explanation/stability.md), so μ = 0.5 leaves too little margin and the warning says so; μ
    = 0.7 does
    not."""
    real = "formctl/scenarios/epuck3-real.yaml"
    notices: list[str] = []
    check_mu(load_scenario(real, ["plant.pose_delay=0.2", "controller.mu=0.5"]), notices.append)
    (text,) = notices
    assert "5 tick(s) of delay" in text and "below mu = 0.408 s" in text
    check_mu(load_scenario(real, ["plant.pose_delay=0.2", "controller.mu=0.7"]), notices.append)
    assert len(notices) == 1


def test_a_drives_loop_holds_the_heap_out_of_the_collector_and_gives_it_back():
    """Objects made before the loop are not searched by a collection during it (a full one took
    80-90 ms in a process of 200,000 objects); a process that had frozen none gets its heap back,
    one that had (`formctl drive`, after its imports) keeps it frozen."""
    import gc

    from formctl.experiments.drive import heap_held

    frozen_here = gc.get_freeze_count()  # a command's main() run in this process froze some
    gc.unfreeze()
    try:
        kept = [[i] for i in range(1000)]
        assert any(o is kept for o in gc.get_objects())
        with heap_held():
            assert not any(o is kept for o in gc.get_objects())  # what a collection searches
            during = [[i] for i in range(10)]
            assert any(o is during for o in gc.get_objects())  # the loop's own: searched
        assert gc.get_freeze_count() == 0 and any(o is kept for o in gc.get_objects())
        gc.freeze()
        frozen = gc.get_freeze_count()
        with heap_held():
            pass
        assert gc.get_freeze_count() >= frozen  # still frozen, as `formctl drive` left it
    finally:
        gc.unfreeze()
        if frozen_here:
            gc.freeze()
