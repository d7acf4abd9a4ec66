"""`formctl drive` end to end against the emulated e-pucks on loopback: the same runner,
controller and results as `formctl run`, zero speeds at the robots on every way out.

Runs are short (2–3 s of real time at 20 Hz); assertions are on counts, states and recorded
metrics, never on how long something took.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from formctl.backends.epuck.emulator import Emulator, Fault, TrackerConfig
from formctl.cli import app
from formctl.disturbance import Disturbance
from formctl.loop.runner import build_batch
from formctl.scenario import load_scenario
from tests.conftest import session_pose_key
from tests.ports import free_tcp_ports, free_udp_port

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "formctl" / "scenarios" / "epuck3.yaml")
FORMCTL = str(Path(sys.executable).parent / "formctl")


def emulator_for(sets: list[str], tracker_port: int | None = None, faults=()) -> Emulator:
    """The emulated robots of epuck3 (start poses, disturbances), with the tracker optional."""
    s = load_scenario(SCENARIO, sets)
    n = s.formation.robots
    dist = Disturbance.build([s.disturbance], n)
    tracker = None
    if tracker_port is not None:
        tracker = TrackerConfig(
            port=tracker_port,
            rate=50,
            noise_xy=s.sensing.noise_xy,
            noise_psi=s.sensing.noise_psi,
            ids=[s.robot(i).tracker_id or i for i in range(n)],
            key=session_pose_key(),  # what drive finds by default (tests/conftest.py)
        )
    return Emulator(
        n,
        poses=build_batch([s]).initial[0],
        disturbance=lambda t: dist(np.asarray(t))[0],
        tracker=tracker,
        faults=list(faults),
    )


def drive(emu: Emulator, out: Path, *extra: str):
    args = ["drive", SCENARIO, "--out", str(out), "--no-plots"]
    for url in emu.urls:
        args += ["-p", url]
    return CliRunner().invoke(app, args + list(extra))


def run_folder(out: Path) -> Path:
    (folder,) = (out / "epuck3").iterdir()
    return folder


# ----------------------------------------------------------------------------------------------
# Normal end, and the paper's comparison on the emulated robots


DISTURBED = ["disturbance.scale=2"]


@pytest.fixture(scope="module")
def adaptive_and_baseline(tmp_path_factory, stopped):
    """Two 3 s drives of the three-robot column under twice epuck3's disturbance, poses from the
    emulated tracker: with Θ and without."""
    runs = {}
    for name, sets in (("adaptive", []), ("baseline", ["controller.adaptive=false"])):
        out = tmp_path_factory.mktemp(name)
        port = free_udp_port()
        with emulator_for(DISTURBED + sets, tracker_port=port) as emu:
            set_args = [a for s in DISTURBED + sets for a in ("--set", s)]
            result = drive(
                emu, out, "--poses", f"udp://127.0.0.1:{port}", "--duration", "3", *set_args
            )
            runs[name] = (
                result,
                run_folder(out) if result.exit_code == 0 else None,
                [r.speeds for r in emu.robots] if stopped(emu) else "moving",
                emu.robots[0].history[-1],
            )
    return runs


@pytest.mark.realtime
def test_a_normal_drive_writes_the_run_folder_and_stops_the_robots(adaptive_and_baseline):
    result, folder, speeds, last = adaptive_and_baseline["adaptive"]
    assert result.exit_code == 0, result.output
    assert speeds == [(0, 0)] * 3
    assert last[1:] == (0, 0)  # the last command each robot received was a stop
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["backend"] == "robots" and summary["status"] == "complete"
    assert summary["ticks"] == summary["ticks_planned"] == 60  # 3 s at 20 Hz
    robots = summary["robots"]
    assert robots["ticks"] == 60 and robots["stale_pose_stops"] == 0
    assert all(link["timeouts"] == link["corrupt"] == 0 for link in robots["links"])
    link = pd.read_csv(folder / "link.csv")
    assert len(link) == 60 * 3 and set(link["robot"]) == {0, 1, 2}
    assert (link["left"].abs() <= 1000).all() and (link["right"].abs() <= 1000).all()
    ts = pd.read_csv(folder / "timeseries.csv")
    assert len(ts) == 60 * 3
    assert not (folder / "INCOMPLETE").exists()
    assert "results:" in result.output and "missed deadlines" in result.output


@pytest.mark.realtime
def test_the_formation_follows_the_path_within_the_papers_criteria(adaptive_and_baseline):
    # the paper: formation within 5 % of the 0.2 m spacing, path within 0.01 m (steady regime)
    _, folder, _, _ = adaptive_and_baseline["adaptive"]
    v = json.loads((folder / "summary.json").read_text())["variants"]["adaptive"]
    assert v["formation_error_max_pct"] < 5.0
    assert v["path_deviation_max_m"] < 0.01
    assert v["pass"]


@pytest.mark.realtime
def test_the_adaptive_contour_beats_the_baseline_under_disturbance(adaptive_and_baseline):
    (_, fa, _, _), (rb, fb, speeds, _) = (
        adaptive_and_baseline["adaptive"],
        adaptive_and_baseline["baseline"],
    )
    assert rb.exit_code == 0, rb.output
    assert speeds == [(0, 0)] * 3
    a = json.loads((fa / "summary.json").read_text())["variants"]["adaptive"]
    b = json.loads((fb / "summary.json").read_text())["variants"]["baseline"]
    # the paper: 0.01 m with Θ against 0.05 m without (5×); over 3 s here, at least 3×
    assert a["path_deviation_rms_m"] * 3 < b["path_deviation_rms_m"]
    assert a["formation_error_rms_pct"] * 3 < b["formation_error_rms_pct"]
    assert not b["pass"]


# ----------------------------------------------------------------------------------------------
# Faults: every one ends with zero speeds at the robots and one clear error line


@pytest.mark.realtime
@pytest.mark.parametrize(
    ("fault", "message"),
    [
        (Fault("silence", robot=1, after=20), "3 timeouts, 0 corrupt"),
        (Fault("short", robot=1, after=20), "0 timeouts, 3 corrupt"),
        (Fault("garbage", robot=1, after=20), "corrupt"),
        (Fault("delay", robot=1, after=20, seconds=0.5), "3 timeouts, 0 corrupt"),
        (Fault("drop", robot=1, after=20), "link lost"),
    ],
    ids=lambda x: x.kind if isinstance(x, Fault) else "",
)
def test_a_link_fault_stops_every_robot_with_a_clear_error(tmp_path, fault, message, stopped):
    with emulator_for([], faults=[fault]) as emu:
        result = drive(emu, tmp_path, "--duration", "5")
        assert stopped(emu)
    assert result.exit_code == 3, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith("error: robot 1 (socket://127.0.0.1:")
    assert message in errors[0]
    summary = json.loads((run_folder(tmp_path) / "summary.json").read_text())
    assert summary["status"] == "failed" and 0 < summary["ticks"] < 100
    assert summary["robots"]["commands_expired"] == 0  # the stop came first, not the watchdog
    assert (run_folder(tmp_path) / "INCOMPLETE").exists()


@pytest.mark.realtime
def test_stale_poses_stop_every_robot(tmp_path, stopped):
    port = free_udp_port()
    with emulator_for([], tracker_port=port, faults=[Fault("tracker-off", after=60)]) as emu:
        result = drive(
            emu,
            tmp_path,
            "--poses",
            f"udp://127.0.0.1:{port}",
            "--duration",
            "5",
            "--lost-abort",
            "0.2",
        )
        assert stopped(emu)
    assert result.exit_code == 3, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "lost" in errors[0] and "robots stopped" in errors[0]
    assert "older than 0.3 s, robots stopped" in result.output
    summary = json.loads((run_folder(tmp_path) / "summary.json").read_text())
    assert summary["robots"]["stale_pose_stops"] == 1


@pytest.mark.realtime
def test_no_robot_answers(tmp_path):
    with Emulator(1, faults=[Fault("silence")]) as emu:
        result = drive(
            emu,
            tmp_path,
            "--duration",
            "2",
            "--set",
            "formation.robots=1",
            "--set",
            "robots=[{}]",
            "--set",
            "disturbance.robots=[]",
        )
    assert result.exit_code == 3
    assert "selector at 8" in result.output
    assert not (tmp_path / "epuck3").exists()  # nothing was recorded: no folder


# ----------------------------------------------------------------------------------------------
# Signals, in a real subprocess


@pytest.mark.realtime
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_drive_stops_the_robots_and_keeps_the_results(
    tmp_path, sig, wait_for, stopped
):
    with emulator_for([]) as emu:
        cmd = [FORMCTL, "drive", SCENARIO, "--out", str(tmp_path), "--no-plots", "--duration", "20"]
        for url in emu.urls:
            cmd += ["-p", url]
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, "COLUMNS": "120"},
        )
        try:
            # interrupt once the robots are driving: 21 frames each is the zero frame + 20 ticks
            driving = wait_for(
                lambda: proc.poll() is not None or all(r.frames >= 21 for r in emu.robots),
                timeout=60,
            )
            assert driving and proc.poll() is None, proc.communicate(timeout=30)[0]
            assert any(r.speeds != (0, 0) for r in emu.robots)
            frames = [r.frames for r in emu.robots]  # what each robot had received, ≥ 21
            proc.send_signal(sig)
            output, _ = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert stopped(emu)
    assert proc.returncode == 130, output
    assert f"{sig.name}: stopping the robots" in output
    folder = run_folder(tmp_path)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == sig.name
    ticks, robots = summary["ticks"], summary["robots"]
    assert 0 < ticks < 400  # 20 s at 20 Hz planned
    # A tick's command frame is sent before the tick is recorded, and a signal only raises the
    # stop flag, so every tick whose frame a robot had received before the signal was recorded.
    # Each robot's frames are: the zero frame of reset, one per tick, one per retry, and at most
    # two per watchdog brake (a stop, retried once). No timing tolerance: the counts bound it.
    for received, link in zip(frames, robots["links"], strict=True):
        assert received - 1 - link["retries"] - 2 * robots["commands_expired"] <= ticks
    assert len(pd.read_csv(folder / "timeseries.csv")) == summary["ticks"] * 3
    assert len(pd.read_csv(folder / "link.csv")) == summary["ticks"] * 3
    assert (folder / "INCOMPLETE").exists()  # marked as not finished, by results.py's rule


@pytest.mark.realtime
def test_drive_against_formctl_emulate(tmp_path):
    """The two commands as a user runs them: `formctl emulate` in its own process, `formctl
    drive --port socket://…` without a scenario (column3's leader path, odometry, 20 Hz)."""
    base = free_tcp_ports(1)
    status = tmp_path / "status.json"
    emu = subprocess.Popen(
        [
            FORMCTL,
            "emulate",
            "--robots",
            "1",
            "--listen",
            f"socket://127.0.0.1:{base}",
            "--status",
            str(status),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=ROOT,
    )
    try:
        assert emu.stdout is not None
        assert emu.stdout.readline().strip() == f"robot 0: socket://127.0.0.1:{base}"
        result = CliRunner().invoke(
            app,
            [
                "drive",
                "--robots",
                "1",
                "--port",
                f"socket://127.0.0.1:{base}",
                "--duration",
                "2",
                "--out",
                str(tmp_path),
                "--no-plots",
            ],
        )
        emu.send_signal(signal.SIGINT)
        emu_out, _ = emu.communicate(timeout=20)
    finally:
        if emu.poll() is None:
            emu.kill()
            emu.wait()
    assert result.exit_code == 0, result.output
    assert "driving at 20 Hz" in result.output  # column3 is a 100 Hz simulation scenario
    (folder,) = (tmp_path / "column3").iterdir()
    assert json.loads((folder / "summary.json").read_text())["robots"]["ticks"] == 40
    state = json.loads(status.read_text())
    assert state[0]["speeds"] == [0, 0] and state[0]["frames"] >= 40
    assert "robot 0: last speeds 0 0 steps/s" in emu_out


def test_the_scenarios_drive_section_is_read_and_validated():
    """drive.poses and friends come from the scenario; bad values are exit 2, before any port."""
    res = CliRunner().invoke(
        app, ["drive", "-n", "1", "-p", "socket://127.0.0.1:9", "--set", "drive.poses=bogus"]
    )
    assert res.exit_code == 2 and "'bogus'" in res.stderr
    res = CliRunner().invoke(
        app, ["drive", "-n", "1", "-p", "socket://127.0.0.1:9", "--set", "drive.cmd_timeout=-1"]
    )
    assert res.exit_code == 2 and "drive.cmd_timeout: Input should be greater than 0" in res.stderr
    s = load_scenario(ROOT / "formctl" / "scenarios" / "epuck3.yaml")
    assert s.drive.poses == "odom" and s.drive.stale_after == 0.3


# ----------------------------------------------------------------------------------------------
# Bad input and unusable output: one line, a fixed code, and no robot moved


def _errors(result) -> list[str]:
    return [line for line in result.output.splitlines() if line.startswith("error:")]


@pytest.mark.parametrize("value", ["inf", "nan", "-1", "0", "1e9"])
def test_drive_duration_must_be_finite_and_bounded(tmp_path, value):
    with Emulator(3) as emu:
        result = drive(emu, tmp_path, "--duration", value)
        assert all(r.connections == 0 for r in emu.robots)  # refused before any port opened
    assert result.exit_code == 2, result.output
    (line,) = _errors(result)
    assert line.startswith("error: --duration ") and "finite run length" in line


def test_an_unwritable_results_folder_is_refused_before_a_robot_moves(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with Emulator(3) as emu:
        result = drive(emu, blocker / "results", "--duration", "2")
        assert all(r.frames == 0 and r.connections == 0 for r in emu.robots)
    assert result.exit_code == 3, result.output
    (line,) = _errors(result)
    assert "cannot write the drive's results there" in line and str(blocker) in line
    assert "Traceback" not in result.output


def test_a_full_disk_is_refused_before_a_robot_moves(tmp_path, monkeypatch):
    import shutil

    from formctl.results import store

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(store.shutil, "disk_usage", lambda _p: usage._replace(free=1000))
    with Emulator(3) as emu:
        result = drive(emu, tmp_path, "--duration", "2")
        assert all(r.frames == 0 and r.connections == 0 for r in emu.robots)
    assert result.exit_code == 3, result.output
    (line,) = _errors(result)
    assert "0.0 MB free, the drive's results need about" in line
    assert not (tmp_path / "epuck3").exists()


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--listen", "socket://127.0.0.1:99999"], "--listen socket://127.0.0.1:99999: port 99999"),
        (["--listen", "socket://127.0.0.1:0"], "port 0 out of range"),
        (["--robots", "3", "--listen", "socket://127.0.0.1:65534"], "PORT+2"),
        (["--tracker", "udp://127.0.0.1:5005", "--tracker-rate", "0"], "--tracker-rate 0"),
        (["--tracker-rate", "nan"], "--tracker-rate nan"),
        (["--status", "/nonexistent/dir/status.json"], "--status /nonexistent/dir"),
        (["--fault", "silence:robot=99"], "robot=99 is outside [0, 0]"),
        (["--fault", "delay:seconds=nan"], "seconds=nan"),
        (["--fault", "drop:count=0"], "count=0"),
        (["--duration", "-1"], "--duration -1"),
        (["--duration", "inf"], "--duration inf"),
    ],
)
def test_emulate_refuses_bad_options_in_one_line(args, expect, tmp_path):
    result = CliRunner().invoke(app, ["emulate", "--robots", "1", *args])
    assert result.exit_code == 2, result.output
    (line,) = _errors(result)
    assert expect in line
    assert "Traceback" not in result.output and "robot 0:" not in result.output


def test_emulate_status_is_written_whole(tmp_path):
    status = tmp_path / "status.json"
    result = CliRunner().invoke(
        app, ["emulate", "--robots", "2", "--listen", "socket://127.0.0.1:0", "--pty",
              "--duration", "0.2", "--status", str(status)]
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert [s["robot"] for s in json.loads(status.read_text())] == [0, 1]
    assert not list(tmp_path.glob(".*tmp"))


# Holds the import of the command modules for a second, after telling the test it began.
SLOW_IMPORT = """
import os, pathlib, sys, time
class _Slow:
    def find_spec(self, name, path=None, target=None):
        if name == "formctl.cli.common":
            pathlib.Path(os.environ["FORMCTL_TEST_MARK"]).write_text("importing")
            time.sleep(1.0)
        return None
sys.meta_path.insert(0, _Slow())
"""


@pytest.mark.realtime
@pytest.mark.parametrize("command", [["validate", SCENARIO], ["emulate", "--duration", "5"]])
def test_sigterm_while_the_command_starts_is_a_clean_interrupt(command, tmp_path, wait_for):
    """SIGTERM in the first ~0.3 s (while the command modules are imported) is an
    interrupt (130), not a kill (143). Here it lands for sure during that import (held by a
    sitecustomize hook)."""
    (tmp_path / "sitecustomize.py").write_text(SLOW_IMPORT)
    mark = tmp_path / "mark"
    env = {
        **os.environ,
        "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}",
        "FORMCTL_TEST_MARK": str(mark),
    }
    proc = subprocess.Popen(
        [FORMCTL, *command],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
    )
    try:
        assert wait_for(lambda: proc.poll() is not None or mark.exists(), 20)
        proc.send_signal(signal.SIGTERM)
        out, errs = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, (out, errs)
    assert errs.strip().splitlines() == ["interrupted"]


def test_ports_that_disagree_with_the_scenarios_robots_are_refused_unless_robots_says_so():
    """column3 has 3 robots: one --port is exit 2 in one line (no robot driven); --robots 1
    says to drive the first one; more robots than the scenario has is refused too."""
    res = CliRunner().invoke(app, ["drive", "column3", "-p", "socket://127.0.0.1:9"])
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        "error: 1 --port for the 3 robots of column3: give one --port per robot, "
        "or --robots 1 to drive the first 1"
    ]
    res = CliRunner().invoke(app, ["drive", "column3", "--robots", "4", "-p", "x", "-p", "y"])
    assert res.exit_code == 2 and "column3 has 3 robots" in res.stderr


def test_list_ports_json_is_a_list_of_ports():
    res = CliRunner().invoke(app, ["drive", "--list-ports", "--json"])
    assert res.exit_code == 0
    ports = json.loads(res.stdout)
    assert isinstance(ports, list)
    assert all({"device", "vid_pid", "role", "description"} <= set(p) for p in ports)


@pytest.mark.realtime
def test_drive_json_prints_the_brief_summary_and_the_links(tmp_path):
    with emulator_for([]) as emu:
        result = drive(emu, tmp_path, "--duration", "1", "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert set(doc["variants"]) == {"adaptive"} and doc["run_dir"] == str(run_folder(tmp_path))
    assert len(doc["robots"]["links"]) == 3 and doc["robots"]["ticks"] > 0


@pytest.mark.realtime
def test_a_named_drive_carries_its_name_tags_and_note(tmp_path, stopped):
    with emulator_for([]) as emu:
        result = drive(
            emu, tmp_path, "--duration", "1", "--name", "Lab floor A", "--tag", "floor",
            "--tag", "week 3", "--note", "new tyres", "-q",
        )  # fmt: skip
        assert stopped(emu)
    assert result.exit_code == 0, result.output
    folder = run_folder(tmp_path)
    assert result.stdout == f"{folder}\n"
    assert folder.name.endswith("-Lab-floor-A")  # the slug of the name
    summary = json.loads((folder / "summary.json").read_text())
    assert (summary["name"], summary["tags"], summary["note"]) == (
        "Lab floor A", ["floor", "week 3"], "new tyres",
    )  # fmt: skip
    assert summary["provenance"]["scenario_git"] is not None
