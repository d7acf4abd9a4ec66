"""`formctl drive` against the threats of docs/how-to/real-robots.md ("Threat model"): other
processes'
datagrams on the pose port, a flood, an endless pose file, and the death of the guardian.

Each drive runs against the emulated e-pucks of epuck3 on loopback, its tracker signing with the
test session's pose key (tests/conftest.py). Assertions are on what the drive counted and
recorded (pose statistics, missed deadlines the loop itself counts, exit codes, the last speeds
each robot received), never on how long something took.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from formctl.backends.epuck.auth import split_signed
from tests.cli.test_robots import (
    FORMCTL,
    SCENARIO,
    drive,
    emulator_for,
    free_udp_port,
    run_folder,
)

pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[2]


class Relay:
    """Stands between the emulated tracker and `drive` on loopback, as a hostile local process
    that could see the tracker's datagrams would: forwards each genuine datagram and, before it,
    sends the forgeries it can make — the same poses unsigned and stamped 0.9 s ahead (inside
    the 1 s clock window: accepted, they would hold the genuine poses back as "out of
    order"), with a made-up MAC, and the genuine datagram of five before, sent again."""

    def __init__(self, to: int) -> None:
        self.rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.rx.bind(("127.0.0.1", 0))
        self.rx.settimeout(0.1)
        self.port = self.rx.getsockname()[1]
        self.to = ("127.0.0.1", to)
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sent = {"genuine": 0, "unsigned": 0, "bad_mac": 0, "replayed": 0}
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Relay:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        self._thread.join(5)
        self.rx.close()
        self.tx.close()

    def _run(self) -> None:
        history: list[bytes] = []
        while not self._done.is_set():
            try:
                data = self.rx.recv(65536)
            except TimeoutError:
                continue
            signed = split_signed(data)
            assert signed is not None, data[:80]
            msg = json.loads(signed[1])
            ahead = {k: v for k, v in msg.items() if k != "seq"}
            ahead["t"] += 0.9
            forged = json.dumps({**ahead, "seq": msg["seq"] + 10**6}).encode()
            for kind, d in (
                ("unsigned", json.dumps(ahead).encode()),
                ("bad_mac", b"0" * 64 + b" " + forged),
                ("replayed", history[-5] if len(history) >= 5 else None),
            ):
                if d is not None:
                    self.tx.sendto(d, self.to)
                    self.sent[kind] += 1
            self.tx.sendto(data, self.to)
            self.sent["genuine"] += 1
            history.append(data)


def test_spoofed_and_replayed_datagrams_are_refused_and_the_run_is_unaffected(tmp_path, stopped):
    port = free_udp_port()
    with Relay(port) as relay, emulator_for([], tracker_port=relay.port) as emu:
        result = drive(emu, tmp_path, "--poses", f"udp://127.0.0.1:{port}", "--duration", "3")
        assert stopped(emu)
    assert result.exit_code == 0, result.output
    assert "not authenticated" not in result.output
    summary = json.loads((run_folder(tmp_path) / "summary.json").read_text())
    robots = summary["robots"]
    st = robots["pose_stats"]
    assert robots["pose_key"] is True and summary["poses"] == "emulator"
    # every forgery that reached drive was refused, each for what it is
    assert 0 < st["unsigned"] <= relay.sent["unsigned"]
    assert 0 < st["bad_mac"] <= relay.sent["bad_mac"]
    assert 0 < st["replayed"] <= relay.sent["replayed"]
    # every genuine datagram that reached drive (one pose each) was accepted: nothing else
    # refused, and the received count is the forgeries and the genuine ones
    refused = st["unsigned"] + st["bad_mac"] + st["replayed"]
    assert st["accepted"] == st["received"] - refused > 0
    assert st["out_of_order"] == st["bad_time"] == st["too_fast"] == st["malformed"] == 0
    # the run: no stop for stale poses, the paper's criteria met
    assert robots["stale_pose_stops"] == 0 and robots["ticks"] == 60
    v = summary["variants"]["adaptive"]
    assert v["formation_error_max_pct"] < 5.0 and v["path_deviation_max_m"] < 0.01


def test_without_a_key_drive_warns_once_that_udp_poses_are_not_authenticated(tmp_path):
    port = free_udp_port()
    with emulator_for([], tracker_port=port) as emu:
        # the emulator signs; drive without a key takes signed datagrams as unsigned ones
        result = drive(
            emu,
            tmp_path,
            "--poses",
            f"udp://127.0.0.1:{port}",
            "--duration",
            "1",
            "--pose-key",
            "none",
        )
    assert result.exit_code == 0, result.output
    assert result.output.count("UDP poses are not authenticated") == 1
    summary = json.loads((run_folder(tmp_path) / "summary.json").read_text())
    assert summary["robots"]["pose_key"] is False


# ----------------------------------------------------------------------------------------------
# The flood


FLOOD = """
import json, socket, sys, time
port, seconds = int(sys.argv[1]), float(sys.argv[2])
entries = [{"id": 1000 + i, "x": 0.12345, "y": 0.54321, "theta": 1.2345} for i in range(300)]
data = json.dumps({"t": time.time(), "robots": entries}, separators=(",", ":")).encode()
assert 15000 < len(data) <= 16384, len(data)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
print("flooding", len(data), flush=True)
end = time.monotonic() + seconds
sent = 0
while time.monotonic() < end:
    for _ in range(64):
        try:
            s.sendto(data, ("127.0.0.1", port))
            sent += 1
        except OSError:
            pass
    time.sleep(0.0005)
print(sent, flush=True)
"""


@pytest.mark.parametrize("key", ["session", "none"], ids=["signed", "unauthenticated"])
def test_a_flood_of_16kb_datagrams_of_unknown_ids_misses_no_deadline(tmp_path, key):
    """Another process sends 16 KB datagrams of 300 unknown ids as fast as loopback takes them
    (tens of thousands a second, at the lowest CPU priority) for the whole run. Each read of the
    pose port checks or parses a bounded amount, so every 20 Hz tick keeps its deadline (the
    loop counts the ticks it started late). The flood also fills the port's receive buffer, so
    genuine poses are lost now and then: the staleness rule stops the robots until the next one
    comes; ``--lost-abort`` is raised so those pauses do not end the run."""
    port = free_udp_port()
    flood = subprocess.Popen(
        [sys.executable, "-c", FLOOD, str(port), "6"],
        stdout=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: os.nice(19),  # what is measured is the reads' cost, not a lost core
    )
    try:
        assert flood.stdout is not None and flood.stdout.readline().startswith("flooding")
        with emulator_for([], tracker_port=port) as emu:
            extra = ["--pose-key", "none"] if key == "none" else []
            result = drive(
                emu,
                tmp_path,
                "--poses",
                f"udp://127.0.0.1:{port}",
                "--duration",
                "3",
                "--lost-abort",
                "10",
                *extra,
            )
        flood.wait(20)
        sent = int(flood.stdout.read().split()[-1])
    finally:
        if flood.poll() is None:
            flood.kill()
            flood.wait()
    assert result.exit_code == 0, result.output
    robots = json.loads((run_folder(tmp_path) / "summary.json").read_text())["robots"]
    st = robots["pose_stats"]
    flooded = st["unsigned"] if key == "session" else st["unknown_id"] // 300
    # the flood outran the reads (most of it found the receive buffer full) and reached every
    # read: at least one flood datagram per tick was checked
    assert sent > 10 * flooded and flooded >= robots["ticks"]
    assert robots["ticks"] == 60
    assert robots["missed_deadlines"] == 0, robots
    assert st["accepted"] > 0
    if key == "none":  # parsed, so reads stopped at READ_BYTES and left the rest for later
        assert st["throttled"] > 0


# ----------------------------------------------------------------------------------------------
# An endless pose file, and Ctrl-C while drive waits for the first poses


def _drive_proc(emu, out: Path, *extra: str) -> subprocess.Popen[str]:
    cmd = [FORMCTL, "drive", SCENARIO, "--out", str(out), "--no-plots", *extra]
    for url in emu.urls:
        cmd += ["-p", url]
    return subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "200"},
        process_group=0,
    )


def test_poses_from_dev_zero_are_one_error_line(tmp_path, stopped):
    """/dev/zero never ends and holds no newline: read in bounded pieces, its first NUL byte
    says it is no JSON-lines file (exit 2) before any robot moves."""
    with emulator_for([]) as emu:
        proc = _drive_proc(emu, tmp_path, "--poses", "file:/dev/zero", "--duration", "5")
        try:
            _, errs = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert stopped(emu)
        assert all(left == right == 0 for r in emu.robots for _, left, right in r.history)
    assert proc.returncode == 2, errs
    errors = [line for line in errs.splitlines() if line.startswith("error:")]
    assert errors == [
        "error: file:/dev/zero: line 1: a NUL byte; expected JSON lines (one pose each)"
    ]


def test_the_first_ctrl_c_ends_the_wait_for_the_first_poses(tmp_path, wait_for, stopped):
    """No tracker sends; drive waits up to drive.first_pose_timeout (60 s here) for the first
    poses. One SIGINT ends it: exit 130 within the communicate timeout, far below 60 s."""
    port = free_udp_port()
    with emulator_for([]) as emu:
        proc = _drive_proc(
            emu,
            tmp_path,
            "--poses",
            f"udp://127.0.0.1:{port}",
            "--set",
            "drive.first_pose_timeout=60",
        )
        try:
            # the zero frame of reset reached every robot: drive is waiting for poses
            assert wait_for(
                lambda: proc.poll() is not None or all(r.frames >= 1 for r in emu.robots), 60
            )
            assert proc.poll() is None, proc.communicate(timeout=10)
            proc.send_signal(signal.SIGINT)
            _, errs = proc.communicate(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert stopped(emu)
    assert proc.returncode == 130, errs
    assert "robots stopped" in errs


# ----------------------------------------------------------------------------------------------
# The guardian


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def _guardian_of(pid: int) -> int:
    """The guardian process of the drive ``pid``: its child running the guardian module."""
    for child in _children(pid):
        try:
            cmd = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"formctl.backends.epuck.guardian" in cmd:
            return child
    raise AssertionError(f"no guardian among the children of {pid}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"


def _start_driving(emu, out: Path, wait_for) -> tuple[subprocess.Popen[str], int]:
    proc = _drive_proc(emu, out, "--duration", "30")
    driving = wait_for(
        lambda: proc.poll() is not None or all(r.frames >= 21 for r in emu.robots), 60
    )
    if not driving or proc.poll() is not None:
        proc.kill()
        raise AssertionError(proc.communicate(timeout=10))
    assert any(r.speeds != (0, 0) for r in emu.robots)
    return proc, _guardian_of(proc.pid)


def _end(proc: subprocess.Popen[str], timeout: float = 30) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_when_the_guardian_dies_drive_stops_the_robots_and_exits_3(tmp_path, wait_for, stopped):
    with emulator_for([]) as emu:
        proc, guardian = _start_driving(emu, tmp_path, wait_for)
        os.kill(guardian, signal.SIGKILL)
        _, errs = _end(proc)
        assert stopped(emu)
    assert proc.returncode == 3, errs
    errors = [line for line in errs.splitlines() if line.startswith("error:")]
    assert errors == [
        f"error: the guardian process (pid {guardian}) died (killed by SIGKILL): robots "
        "stopped, since nothing would stop them if formctl died"
    ]
    summary = json.loads((run_folder(tmp_path) / "summary.json").read_text())
    assert summary["status"] == "failed" and 0 < summary["ticks"] < 600


def test_a_process_group_kill_of_drive_leaves_the_guardian_to_stop_the_robots(
    tmp_path, wait_for, stopped
):
    """``kill -9 -PGID`` (a shell job killed whole, a supervisor that kills process groups):
    the guardian runs in its own session, outside drive's group, survives and stops the
    robots."""
    with emulator_for([]) as emu:
        proc, guardian = _start_driving(emu, tmp_path, wait_for)
        assert os.getpgid(guardian) != os.getpgid(proc.pid) == proc.pid
        os.killpg(proc.pid, signal.SIGKILL)
        _end(proc)
        assert proc.returncode == -signal.SIGKILL
        assert stopped(emu)  # the guardian's zeros
        assert wait_for(lambda: not _alive(guardian), 10)  # and then it is gone


def test_sigterm_to_drive_and_guardian_at_once_is_a_clean_stop(tmp_path, wait_for, stopped):
    """What ``systemctl stop`` (KillMode=control-group), ``docker stop`` and ``scancel`` do
    first: SIGTERM to every process of the unit at the same moment. The guardian ignores it;
    drive stops the robots, keeps the results (exit 130) and disarms the guardian, which exits
    without touching the links."""
    with emulator_for([]) as emu:
        proc, guardian = _start_driving(emu, tmp_path, wait_for)
        os.kill(guardian, signal.SIGTERM)
        proc.send_signal(signal.SIGTERM)
        _, errs = _end(proc)
        assert stopped(emu)
        assert wait_for(lambda: not _alive(guardian), 10)
    assert proc.returncode == 130, errs
    assert "guardian" not in errs
    summary = json.loads((run_folder(tmp_path) / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGTERM"
    ts = pd.read_csv(run_folder(tmp_path) / "timeseries.csv")
    assert len(ts) == summary["ticks"] * 3 and np.isfinite(ts["t"]).all()
