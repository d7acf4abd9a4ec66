"""One robot's serial link against the emulated firmware, over real ptys and loopback sockets
(no mocks): handshake, timeouts vs corrupt replies, retries, resynchronisation, safety stops."""

from __future__ import annotations

import os

import numpy as np
import pytest

from formctl.backends.epuck import protocol as proto
from formctl.backends.epuck.backend import EpuckBackend
from formctl.backends.epuck.emulator import Emulator, Fault
from formctl.backends.epuck.link import EpuckLink, LinkError
from formctl.scenario import DriveConfig, RobotConfig

# ----------------------------------------------------------------------------------------------
# One link


@pytest.fixture
def pty_emu():
    with Emulator(1, transport="pty") as emu:
        yield emu


def test_handshake_and_command_over_a_pty(pty_emu):
    link = EpuckLink(pty_emu.urls[0], timeout=0.2)
    link.open()
    try:
        assert link.handshake() == proto.VERSION_REPLY.decode()
        c = link.command(500, -500)
        assert pty_emu.robots[0].speeds == (500, -500)
        assert bytes(pty_emu.robots[0].raw).endswith(proto.encode_actuators(500, -500))
        c2 = link.read_counters()
        assert c2.left >= c.left and c2.right <= c.right  # left forwards, right backwards
        assert link.stats.battery == 3700 and link.stats.timeouts == link.stats.corrupt == 0
    finally:
        link.close()
    assert pty_emu.robots[0].speeds == (0, 0)
    link.close()  # again: nothing happens


def test_the_port_is_exclusive(pty_emu):
    a = EpuckLink(pty_emu.urls[0])
    a.open()
    try:
        with pytest.raises(LinkError, match="cannot open"):
            EpuckLink(pty_emu.urls[0]).open()
    finally:
        a.close()


def test_epuck1_ascii_commands(pty_emu):
    link = EpuckLink(pty_emu.urls[0], model="epuck1", timeout=0.2)
    link.open()
    try:
        link.handshake()
        link.command(300, -300)
        assert pty_emu.robots[0].speeds == (300, -300)
        assert b"D,300,-300\r" in bytes(pty_emu.robots[0].raw)
        assert link.stop()
        assert pty_emu.robots[0].speeds == (0, 0)
        assert bytes(pty_emu.robots[0].raw).endswith(b"S\r")
    finally:
        link.close()


def _faulty(kind, **kw):
    return Emulator(1, transport="pty", faults=[Fault(kind, robot=0, after=2, **kw)])


@pytest.mark.realtime
@pytest.mark.parametrize(
    ("kind", "timeouts", "corrupt"), [("silence", 3, 0), ("short", 0, 3), ("garbage", 0, 3)]
)
def test_timeouts_and_corrupt_replies_are_told_apart(kind, timeouts, corrupt, stopped):
    # requests 0 and 1 (handshake V, zero frame) are answered; every later one is faulty
    with _faulty(kind) as emu:
        link = EpuckLink(emu.urls[0], timeout=0.1, retries=2)
        link.open()
        link.handshake()
        link.command(0, 0)
        with pytest.raises(LinkError) as exc:
            link.command(250, 250)
        msg = exc.value.problems[0]
        assert f"failed 3 times ({timeouts} timeouts, {corrupt} corrupt replies)" in msg
        assert (link.stats.timeouts, link.stats.corrupt, link.stats.retries) == (
            timeouts,
            corrupt,
            2,
        )
        assert emu.robots[0].speeds == (250, 250)  # the commands arrived
        link.close()  # best effort zeros get through even without an answer
        assert stopped(emu)


@pytest.mark.realtime
def test_a_single_lost_reply_is_retried():
    with Emulator(1, transport="pty", faults=[Fault("silence", after=2, count=1)]) as emu:
        link = EpuckLink(emu.urls[0], timeout=0.1, retries=2)
        link.open()
        link.handshake()
        link.command(0, 0)
        link.command(100, 100)
        assert (link.stats.timeouts, link.stats.retries, link.stats.corrupt) == (1, 1, 0)
        link.close()


@pytest.mark.realtime
def test_a_delayed_reply_is_a_timeout_and_the_late_bytes_are_discarded(stopped):
    with Emulator(
        1, transport="pty", faults=[Fault("delay", after=2, count=1, seconds=0.15)]
    ) as emu:
        link = EpuckLink(emu.urls[0], timeout=0.1, retries=3)
        link.open()
        link.handshake()
        link.command(0, 0)
        link.command(100, 100)
        assert link.stats.timeouts == 1
        for _ in range(3):  # the stream is in step again
            link.command(100, 100)
        assert emu.robots[0].speeds == (100, 100)
        link.close()
        assert stopped(emu)


@pytest.mark.realtime
def test_counters_read_after_a_late_reply_are_not_taken_for_a_jump(stopped):
    """The host took a reply 0.1 s after the robot read its counters (a stall: a loaded machine,
    a slow USB hub). The next counters moved 100 steps at full speed although the two replies
    arrived a few ms apart; the two readings can be as far apart as the previous request and
    this reply, which is the window the plausibility check allows. A jump beyond what the
    wheels can do in that window is still a corrupt reply."""
    with Emulator(
        1, transport="pty", faults=[Fault("delay", after=2, count=1, seconds=0.1)]
    ) as emu:
        link = EpuckLink(emu.urls[0], timeout=0.4, retries=0)
        link.open()
        link.handshake()
        link.command(proto.FIRMWARE_SPEED_LIMIT, proto.FIRMWARE_SPEED_LIMIT)
        before = link.command(proto.FIRMWARE_SPEED_LIMIT, proto.FIRMWARE_SPEED_LIMIT)  # late
        after = link.command(proto.FIRMWARE_SPEED_LIMIT, proto.FIRMWARE_SPEED_LIMIT)
        assert after.left - before.left >= 80  # ~0.1 s of full speed between the readings
        assert link.stats.corrupt == link.stats.timeouts == 0
        link._last = type(after)(after.left - 2000, after.right, after.t)  # 2 s of steps in ms
        with pytest.raises(LinkError, match="jumped"):
            link.command(0, 0)
        link.close()
        assert stopped(emu)


def test_a_cut_frame_is_completed_before_the_stop(pty_emu, stopped):
    link = EpuckLink(pty_emu.urls[0], timeout=0.2)
    link.open()
    link.handshake()
    link.command(800, 800)
    link._ser.write(proto.encode_actuators(900, 900)[:9])  # the rest never made it
    link._dirty = True
    assert link.stop()
    assert stopped(pty_emu)
    link.close()


def test_a_half_frame_left_by_a_dead_host_is_completed_with_zeros_first(pty_emu):
    # a previous host died after "F7 00": the firmware waits for 18 more payload bytes, and
    # the handshake's "\r" and "V\r" would become wheel speeds (0x560d clamped to 1100)
    fd = os.open(pty_emu.urls[0], os.O_RDWR | os.O_NOCTTY)
    os.write(fd, proto.encode_actuators(900, 900)[:2])
    os.close(fd)
    be = EpuckBackend([RobotConfig()], pty_emu.urls, np.zeros((1, 3)), 0.05, DriveConfig())
    be.reset()
    be.close()
    assert [speeds for _, *speeds in pty_emu.robots[0].history] == [[0, 0]] * 3


def test_a_dropped_socket_link_is_reopened_to_stop_the_robot(stopped):
    with Emulator(1, faults=[Fault("drop", after=3)]) as emu:
        link = EpuckLink(emu.urls[0], timeout=0.1)
        link.open()
        link.handshake()
        link.command(0, 0)
        link.command(400, 400)
        with pytest.raises(LinkError, match="link lost"):
            for _ in range(3):
                link.command(400, 400)
        assert emu.robots[0].speeds == (400, 400)  # the firmware has no watchdog
        link.close()
        assert stopped(emu)
        assert emu.robots[0].connections == 2


def test_a_silent_port_fails_the_handshake_with_a_hint():
    with Emulator(1, transport="pty", faults=[Fault("silence")]) as emu:
        link = EpuckLink(emu.urls[0], timeout=0.05, retries=1)
        link.open()
        with pytest.raises(LinkError, match="selector at 8"):
            link.handshake()
        link.close()
