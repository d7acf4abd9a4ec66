"""The guardian stops the robots when the driving process dies, whatever kills it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from formctl.backends.epuck import protocol as proto
from formctl.backends.epuck.emulator import Emulator
from formctl.backends.epuck.firmware import FirmwareParser
from formctl.backends.epuck.guardian import GuardedLink, stop_bytes

ROOT = Path(__file__).resolve().parents[3]

# A driving process reduced to what matters: arm the guardian, set the wheels turning on
# every robot, then keep going until killed (or end cleanly when told to).
DRIVER = textwrap.dedent(
    """
    import json, sys, time, serial
    from formctl.backends.epuck import protocol as proto
    from formctl.backends.epuck.guardian import Guardian, GuardedLink
    urls, model, clean = json.loads(sys.argv[1]), sys.argv[2], sys.argv[3] == "clean"
    g = Guardian([GuardedLink(u, model) for u in urls]).start()
    links = [serial.serial_for_url(u, timeout=0.2) for u in urls]
    for ser in links:
        ser.write(proto.encode_actuators(400, -300) if model == "epuck2" else b"D,400,-300\\r")
    print("driving", g.pid, flush=True)
    if clean:
        for ser in links:
            ser.write(proto.encode_actuators(0, 0))
            ser.close()
        g.disarm()
        sys.exit(0)
    # half a frame on the wire when the end comes: the guardian must complete it first
    links[0].write(proto.encode_actuators(500, 500)[:4])
    time.sleep(600)
    """
)


def _start_driver(urls: list[str], clean: bool = False) -> tuple[subprocess.Popen[str], int]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", DRIVER, json.dumps(urls), "epuck2", "clean" if clean else "kill"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("driving"), proc.communicate(timeout=10)
    return proc, int(line.split()[1])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.realtime
@pytest.mark.parametrize("transport", ["socket", "pty"])
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSEGV, signal.SIGTERM])
def test_robots_stop_within_a_second_when_the_driver_dies(transport, sig, wait_for):
    with Emulator(2, transport=transport) as emu:
        proc, guardian_pid = _start_driver(emu.urls)
        try:
            assert wait_for(lambda: all(r.speeds != (0, 0) for r in emu.robots), 5)
            proc.send_signal(sig)
            proc.wait(timeout=10)
            t0 = time.monotonic()
            stopped = wait_for(lambda: all(r.speeds == (0, 0) for r in emu.robots), 1.0)
            elapsed = time.monotonic() - t0
        finally:
            if proc.poll() is None:
                proc.kill()
        assert stopped, [r.speeds for r in emu.robots]
        assert elapsed < 1.0
        # the half frame the driver left was completed with zeros, not read as speeds
        assert emu.robots[0].speeds == (0, 0)
        assert wait_for(lambda: not _alive(guardian_pid), 5), "the guardian lingers"


@pytest.mark.realtime
def test_a_clean_end_disarms_the_guardian_without_touching_the_links(wait_for):
    with Emulator(1) as emu:
        proc, guardian_pid = _start_driver(emu.urls, clean=True)
        assert proc.wait(timeout=10) == 0
        assert wait_for(lambda: not _alive(guardian_pid), 5)
        time.sleep(0.2)
        assert emu.robots[0].connections == 1  # the driver's own, never the guardian's


@pytest.mark.realtime
def test_the_guardian_is_out_of_the_terminals_reach(wait_for):
    """Ctrl-C, Ctrl-Z and a closed terminal go to the foreground process group: the guardian
    has a session of its own."""
    with Emulator(1) as emu:
        proc, guardian_pid = _start_driver(emu.urls)
        try:
            assert os.getsid(guardian_pid) == guardian_pid != os.getsid(proc.pid)
        finally:
            proc.kill()
            proc.wait()
        assert wait_for(lambda: emu.robots[0].speeds == (0, 0), 1.0)


def _final_speeds(events) -> tuple[int, int] | None:
    """The wheel speeds a robot ends at after ``events`` (None: never set)."""
    speeds = None
    for e in events:
        if e[0] == "actuators" and not e[1].flags & proto.FLAG_SET_STEPS:
            speeds = (e[1].left, e[1].right)
        elif e[0] == "speed":
            speeds = (e[1], e[2])
        elif e[0] == "ascii" and e[1].startswith(b"D,"):
            try:
                speeds = tuple(int(v) for v in e[1][2:].split(b","))
            except ValueError:  # a cut line completed with zeros: some speed, unknown
                speeds = (-1, -1)
        elif e[0] == "ascii" and e[1] == b"S":
            speeds = (0, 0)
    return speeds


@pytest.mark.parametrize("model", ["epuck2", "epuck1"])
def test_stop_bytes_end_in_zero_speeds_after_any_cut_frame(model):
    """Whatever prefix of a speed command was on the wire, the robot ends at (0, 0)."""
    frame = proto.encode_actuators(700, -700) if model == "epuck2" else proto.ascii_speed(700, -700)
    for cut in range(len(frame) + 1):
        events = FirmwareParser().feed(frame[:cut] + stop_bytes(model))
        assert _final_speeds(events) == (0, 0), (cut, events)


def test_guarded_link_defaults_to_the_epuck2_protocol():
    assert GuardedLink("socket://127.0.0.1:1").model == "epuck2"
