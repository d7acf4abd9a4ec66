"""Robot runs judged against ground truth, through the CLI as a user runs it, without hardware:
`formctl emulate --camera` (the emulated robots seen by a synthetic overhead camera) →
`formctl track --stream` → `formctl drive --poses udp://…`, with the emulator's true poses as
``--truth``; and an odometry drive, UNVERIFIED without a truth stream.

Short real-time runs (14 s at 20 Hz, judged over the last 6 s); assertions on verdicts,
counts and recorded poses, never on how long something took. The camera is 640×360 over an
arena cut to the run (anchors around the start poses and the 0.56 m the leader covers in 14 s
at 0.04 m/s): its 5 cm markers span ~23 px, as at 1280×720 over the 2 × 1.5 m arena of the
accuracy tests, at a quarter of the pixels — the rehearsal must keep up on a loaded two-core
machine.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.cli.test_robots import free_tcp_ports, free_udp_port

pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "formctl" / "scenarios" / "epuck3.yaml")
FORMCTL = str(Path(sys.executable).parent / "formctl")
ANCHORS = (
    "tracking.anchors=[{id: 46, position: [-0.45, -0.3]}, {id: 47, position: [0.75, -0.3]}, "
    "{id: 48, position: [0.75, 0.3]}, {id: 49, position: [-0.45, 0.3]}]"
)
#: The emulator's true poses as the truth stream: its tracker without sensing noise.
NOISELESS = ["--set", "sensing.noise_xy=0", "--set", "sensing.noise_psi=0"]


def lines_until(proc: subprocess.Popen, prefix: str, timeout: float = 60.0) -> list[str]:
    """Read ``proc``'s stdout lines until one starts with ``prefix`` (all lines read)."""
    assert proc.stdout is not None
    got: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        got.append(line.rstrip("\n"))
        if line.startswith(prefix):
            return got
    raise AssertionError(f"no line {prefix!r} from {proc.args[:2]}: {got}")


def stop(proc: subprocess.Popen) -> str:
    """SIGINT (Ctrl-C), then its remaining output ("" when it was already collected)."""
    if proc.returncode is not None:
        return ""
    if proc.poll() is None:
        proc.send_signal(2)
    try:
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return out or ""


@contextmanager
def camera_chain(tmp_path: Path) -> Iterator[dict]:
    """`formctl emulate --camera … --tracker …` and `formctl track --stream … --send …`,
    running; yields the ports, the processes and the status file."""
    base, frames = free_tcp_ports(3), free_tcp_ports(1)
    poses, truth = free_udp_port(), free_udp_port()
    status = tmp_path / "status.json"
    emu = subprocess.Popen(
        [
            FORMCTL, "emulate", SCENARIO, "--set", ANCHORS, *NOISELESS,
            "--listen", f"socket://127.0.0.1:{base}", "--status", str(status),
            "--tracker", f"udp://127.0.0.1:{truth}",
            "--camera", f"tcp://127.0.0.1:{frames}", "--camera-size", "640x360",
            "--camera-rate", "30", "--camera-calibration", str(tmp_path / "cal.json"),
        ],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
    )  # fmt: skip
    track = None
    try:
        head = lines_until(emu, "camera:")
        assert f"camera: tcp://127.0.0.1:{frames} at 30 Hz" in head[-1]
        track = subprocess.Popen(
            [
                FORMCTL, "track", "-S", SCENARIO, "--set", ANCHORS,
                "--stream", f"tcp://127.0.0.1:{frames}",
                "--calibration", str(tmp_path / "cal.json"),
                "--send", f"udp://127.0.0.1:{poses}", "--log", str(tmp_path / "track.csv"),
            ],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        )  # fmt: skip
        yield {
            "ports": [f"socket://127.0.0.1:{base + i}" for i in range(3)],
            "poses": f"udp://127.0.0.1:{poses}",
            "truth": f"udp://127.0.0.1:{truth}",
            "emu": emu,
            "track": track,
            "status": status,
        }
    finally:
        if track is not None:
            stop(track)
        stop(emu)


def drive_args(chain: dict, out: Path, *extra: str) -> list[str]:
    args = [FORMCTL, "drive", SCENARIO, "--out", str(out), "--no-plots"]
    for p in chain["ports"]:
        args += ["-p", p]
    return args + list(extra)


@pytest.fixture
def chain(tmp_path) -> Iterator[dict]:
    """A running camera chain; stopped (its emulator's status written) by `finish`."""
    with camera_chain(tmp_path) as c:
        yield {**c, "tmp": tmp_path}


def finish(chain: dict) -> list[dict]:
    """Stop the chain's emulator (Ctrl-C); each robot's final state from its status file."""
    stop(chain["track"])
    stop(chain["emu"])
    return json.loads(chain["status"].read_text())


def test_emulator_camera_tracker_drive_keeps_the_formation_judged_on_true_poses(tmp_path, chain):
    drive = subprocess.run(
        drive_args(
            chain, tmp_path / "r", "--poses", chain["poses"], "--truth", chain["truth"],
            "--duration", "14", "--set", "time.settle=8", "--check",
        ),
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert drive.returncode == 0, drive.stdout + drive.stderr
    (folder,) = (tmp_path / "r" / "epuck3").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["poses"] == "emulator" and summary["truth"] == chain["truth"]
    assert "measured on emulator poses" in drive.stdout
    robots = summary["robots"]
    # control saw the camera: every datagram on --poses came from `formctl track`
    assert robots["pose_stats"]["from_camera"] == robots["pose_stats"]["received"] > 100
    assert robots["truth_stats"]["from_emulator"] > 100
    v = summary["variants"]["adaptive"]
    # the paper's criteria, on the true poses: 5 % of the 0.2 m spacing, 0.01 m of the path
    assert v["pass"] and v["formation_error_max_pct"] < 5.0 and v["path_deviation_max_m"] < 0.01
    assert v["steady_ticks"] >= 0.9 * 120  # truth fresh at (nearly) every steady tick
    # robots stopped at the end, and the last recorded pose is the emulator's true one
    state = finish(chain)
    assert [s["speeds"] for s in state] == [[0, 0]] * 3
    ts = pd.read_csv(folder / "timeseries.csv")
    last = ts[ts["t"] == ts["t"].max()].sort_values("robot")
    true_end = np.array([s["pose"][:2] for s in state])
    # one tick of motion at 0.04 m/s (2 mm) and the stop ramp separate them at most
    assert np.abs(last[["x", "y"]].to_numpy() - true_end).max() < 0.005
    # an epoch column lines the run up with track.csv: 20 Hz ticks, within the tracker's span
    epoch = ts["epoch"].to_numpy()[::3]
    # real time: ticks always advance, and at 20 Hz on average (one late tick on a loaded
    # machine is a missed deadline, counted by drive, not an error of the epoch column)
    assert np.all(np.diff(epoch) > 0)
    assert np.median(np.diff(epoch)) == pytest.approx(0.05, abs=0.005)
    log = pd.read_csv(chain["tmp"] / "track.csv")
    assert log["t"].min() < epoch[0] and epoch[-1] <= log["t"].max() + 0.5


def test_a_camera_that_disappears_mid_run_stops_the_robots(tmp_path, chain):
    drive = subprocess.Popen(
        drive_args(chain, tmp_path / "r", "--poses", chain["poses"], "--duration", "12"),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        head = lines_until(drive, "tick ")  # ~5 s in: the robots are driving
        chain["track"].kill()  # the camera tracker is gone: no more poses
        rest, _ = drive.communicate(timeout=60)
    finally:
        stop(drive)
    stopped = finish(chain)
    out = "\n".join(head) + "\n" + rest
    assert drive.returncode == 3, out
    assert "older than 0.3 s, robots stopped" in out
    errors = [line for line in out.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "lost" in errors[0] and "robots stopped" in errors[0]
    assert [s["speeds"] for s in stopped] == [[0, 0]] * 3


@pytest.fixture
def one_robot(tmp_path):
    """`formctl emulate --robots 1` (column3's leader, its disturbance) with its true poses on
    a noiseless tracker."""
    base, truth = free_tcp_ports(1), free_udp_port()
    emu = subprocess.Popen(
        [
            FORMCTL, "emulate", "--robots", "1", "--listen", f"socket://127.0.0.1:{base}",
            "--tracker", f"udp://127.0.0.1:{truth}", *NOISELESS,
            "--status", str(tmp_path / "status.json"),
        ],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        lines_until(emu, "tracker:")
        yield f"socket://127.0.0.1:{base}", f"udp://127.0.0.1:{truth}", emu
    finally:
        stop(emu)


def test_odometry_alone_is_unverified_with_the_reason(tmp_path, one_robot):
    port, _, _ = one_robot
    args = [FORMCTL, "drive", "--port", port, "--robots", "1", "--duration", "3"]
    args += ["--out", str(tmp_path)]
    drive = subprocess.run(
        [*args, "--no-plots", "--check"], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert drive.returncode == 1, drive.stdout + drive.stderr  # --check: UNVERIFIED fails
    assert "UNVERIFIED" in drive.stdout and "PASS" not in drive.stdout
    why = [line for line in drive.stdout.splitlines() if line.startswith("UNVERIFIED:")]
    assert len(why) == 1 and "odometry" in why[0] and "--truth" in why[0]
    (folder,) = (tmp_path / "column3").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["poses"] == "odometry" and summary["truth"] is None
    assert summary["variants"]["adaptive"]["pass"] is None


def test_with_the_emulators_truth_the_odometry_run_reports_the_true_deviation(tmp_path, one_robot):
    port, truth, emu = one_robot
    drive = subprocess.run(
        [
            FORMCTL, "drive", "--port", port, "--robots", "1", "--duration", "3",
            "--out", str(tmp_path), "--no-plots", "--truth", truth,
        ],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert drive.returncode == 0, drive.stdout + drive.stderr
    (folder,) = (tmp_path / "column3").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["poses"] == "emulator" and "UNVERIFIED" not in drive.stdout
    v = summary["variants"]["adaptive"]
    # Odometry integrates the commanded wheel steps, which column3's disturbance (slip on v
    # and ω) does not show: the controller believes it is on the path (tens of µm). The truth
    # sees the drift: several times the 0.01 m criterion within 3 s.
    assert v["path_deviation_max_m"] > 0.03 and not v["pass"]
    assert "FAIL" in drive.stdout
    # and what was recorded is the emulator's true pose: the last one is where the robot stopped
    stop(emu)
    (state,) = json.loads((tmp_path / "status.json").read_text())
    ts = pd.read_csv(folder / "timeseries.csv")
    end = ts[["x", "y"]].to_numpy()[-1]
    assert state["speeds"] == [0, 0] and np.hypot(*(end - state["pose"][:2])) < 0.005
