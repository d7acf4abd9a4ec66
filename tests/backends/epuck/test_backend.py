"""The robot backend over N emulated robots: zero speeds on every way out, the watchdog,
deadlines, dry runs, stale poses, a process that forgets close()."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest

from formctl.backends.epuck.backend import EpuckBackend
from formctl.backends.epuck.emulator import Emulator, Fault, TrackerConfig
from formctl.backends.epuck.link import LinkError
from formctl.backends.epuck.trackers import UdpSource
from formctl.errors import InputError, RunError
from formctl.scenario import DriveConfig, RobotConfig

R, L = 0.0205, 0.053
D = 2 * math.pi * R / 1000  # m per step

# ----------------------------------------------------------------------------------------------
# The backend


def backend(emu, **cfg):
    n = emu.n
    dt = cfg.pop("dt", 0.05)
    return EpuckBackend(
        [RobotConfig()] * n, emu.urls, np.zeros((n, 3)), dt, DriveConfig(link_timeout=0.1, **cfg)
    )


@pytest.mark.realtime
def test_zero_speeds_on_open_drive_and_close():
    with Emulator(2, transport="pty") as emu:
        for r in emu.robots:
            r.set_speeds(300, 300, time.monotonic())  # a previous run left them driving
        be = backend(emu)
        obs = be.reset()
        assert [r.speeds for r in emu.robots] == [(0, 0), (0, 0)]
        assert obs.t == 0.0 and obs.poses.shape == (1, 2, 3) and obs.fresh.all()
        u = np.array([[[0.05, 0.0], [0.05, 0.5]]])
        for _ in range(10):
            obs = be.step(u)
        assert emu.robots[0].speeds == (round(0.05 / D), round(0.05 / D))
        left, right = emu.robots[1].speeds
        assert right > left > 0
        assert obs.poses[0, 0, 0] > 0.0
        be.close()
        assert [r.speeds for r in emu.robots] == [(0, 0), (0, 0)]
        be.close()
        table = be.link_table()
        assert len(table["tick"]) == 10 * 2 and set(table["robot"]) == {0, 1}
        s = be.summary()
        assert s["backend"] == "robots" and s["ticks"] == 10


@pytest.mark.realtime
def test_an_exception_in_a_step_stops_the_robots():
    with Emulator(1, transport="pty") as emu:
        be = backend(emu)
        be.reset()
        be.step(np.array([[[0.05, 0.0]]]))
        assert emu.robots[0].speeds != (0, 0)
        with pytest.raises(RunError, match="non-finite"):
            be.step(np.array([[[math.nan, 0.0]]]))
        assert emu.robots[0].speeds == (0, 0)
        be.close()


@pytest.mark.realtime
def test_commands_expire_when_the_controller_stalls(wait_for):
    with Emulator(1, transport="pty") as emu:
        be = backend(emu, cmd_timeout=0.2)
        be.reset()
        be.step(np.array([[[0.05, 0.0]]]))
        assert emu.robots[0].speeds != (0, 0)
        assert wait_for(lambda: emu.robots[0].speeds == (0, 0))  # no step() for > 0.2 s
        assert be.expired == 1
        be.step(np.array([[[0.05, 0.0]]]))  # a fresh command drives again, from zero
        assert emu.robots[0].speeds == (round(0.025 / D),) * 2
        be.close()


@pytest.mark.realtime
def test_a_late_tick_is_counted_as_a_missed_deadline():
    with Emulator(1, transport="pty") as emu:
        be = backend(emu)
        be.reset()
        time.sleep(0.12)  # the controller took longer than a period
        be.step(np.zeros((1, 1, 2)))
        assert be.missed >= 1
        assert be.link_table()["late_ms"][0] > 0
        be.close()


@pytest.mark.realtime
def test_dry_run_sends_no_motor_command_but_zeros():
    with Emulator(1, transport="pty") as emu:
        be = backend(emu, dry_run=True)
        be.reset()
        for _ in range(5):
            be.step(np.array([[[0.1, 0.0]]]))
        be.close()
        assert emu.robots[0].frames >= 2
        assert all((left, right) == (0, 0) for _, left, right in emu.robots[0].history)
        assert be.link_table()["left"][-1] > 0  # what would have been sent is logged


@pytest.mark.realtime
def test_a_failed_link_stops_every_robot(stopped):
    with Emulator(3, faults=[Fault("drop", robot=1, after=6)]) as emu:
        be = backend(emu)
        be.reset()
        with pytest.raises(LinkError, match="robot 1"):
            for _ in range(10):
                be.step(np.array([[[0.05, 0.0]] * 3]))
        assert stopped(emu)  # robot 1 through a new link
        be.close()
        assert stopped(emu)


@pytest.mark.realtime
def test_stale_poses_stop_the_robots_then_the_run(stopped):
    rx = UdpSource(None, 0, ids=[0])
    port = rx.address[1]
    rx.close()
    tracker = TrackerConfig(port=port, rate=50)
    with Emulator(
        1, transport="pty", tracker=tracker, faults=[Fault("tracker-off", after=15)]
    ) as emu:
        be = backend(emu, poses=f"udp://127.0.0.1:{port}", lost_abort=0.2)
        be.reset()
        with pytest.raises(RunError, match="lost"):
            for _ in range(200):
                be.step(np.array([[[0.05, 0.0]]]))
        assert be.stale_stops == 1
        assert stopped(emu)
        be.close()


@pytest.mark.realtime
def test_first_poses_must_arrive():
    with Emulator(1, transport="pty") as emu:
        be = backend(emu, poses="udp://127.0.0.1:0", first_pose_timeout=0.1)
        with pytest.raises(RunError, match="no pose"):
            be.reset()
        assert emu.robots[0].speeds == (0, 0)
        be.close()


@pytest.mark.realtime
def test_a_process_that_forgets_close_still_stops_its_robots(stopped):
    script = (
        "import sys, numpy as np\n"
        "from formctl.backends.epuck.backend import EpuckBackend\n"
        "from formctl.scenario import RobotConfig\n"
        "be = EpuckBackend([RobotConfig()], [sys.argv[1]], np.zeros((1, 3)), 0.05)\n"
        "be.reset()\n"
        "be.step(np.array([[[0.05, 0.0]]]))\n"
        "print(flush=True)\n"
        "# exits without be.close()\n"
    )
    with Emulator(1, transport="pty") as emu:
        proc = subprocess.run(
            [sys.executable, "-c", script, emu.urls[0]], capture_output=True, text=True, timeout=60
        )
        assert proc.returncode == 0, proc.stderr
        assert stopped(emu)
        speeds = [tuple(h[1:]) for h in emu.robots[0].history]
        ramp = round(0.025 / D)  # 0.5 m/s² for one 50 ms tick
        # open, drive, then the exit's stop (and the watchdog's, if the exit took > 0.5 s)
        assert speeds[:2] == [(0, 0), (ramp, ramp)] and set(speeds[2:]) == {(0, 0)}


def test_cmd_timeout_must_exceed_the_period():
    with pytest.raises(InputError, match="cmd_timeout"):
        EpuckBackend(
            [RobotConfig()],
            ["socket://127.0.0.1:1"],
            np.zeros((1, 3)),
            0.5,
            DriveConfig(cmd_timeout=0.4),
        )


# ----------------------------------------------------------------------------------------------
# The guardian and Ctrl-Z


@pytest.mark.realtime
def test_the_guardian_is_armed_before_the_first_command_and_disarmed_on_close(wait_for):
    with Emulator(2, transport="pty") as emu:
        emu.robots[0].pose()  # the emulator's integrator compiled before the first reply is due
        be = backend(emu)
        be.reset()
        assert be.guardian is not None and be.guardian.pid is not None
        proc = be.guardian._proc
        assert proc is not None and proc.poll() is None  # alive, armed, waiting
        be.step(np.array([[[0.05, 0.0], [0.05, 0.0]]]))
        be.close()
        assert proc.poll() == 0  # disarmed: it exited without touching the links
        assert [r.speeds for r in emu.robots] == [(0, 0)] * 2
        dry = backend(emu, dry_run=True)
        dry.reset()
        assert dry.guardian is None  # a dry run never sends a non-zero speed
        dry.close()


@pytest.mark.realtime
def test_pause_brakes_before_suspending_and_resumes_from_standstill():
    port = _free_udp_port()
    tracker = TrackerConfig(port=port, rate=50)
    with Emulator(1, transport="pty", tracker=tracker) as emu:
        emu.robots[0].pose()  # the emulator's integrator compiled before the first reply is due
        be = backend(emu, poses=f"udp://127.0.0.1:{port}")
        be.reset()
        u = np.array([[[0.05, 0.0]]])
        for _ in range(5):
            be.step(u)
        assert emu.robots[0].speeds != (0, 0)
        seen = []

        def suspend():  # what the process would be doing while stopped: nothing
            seen.append(emu.robots[0].speeds)
            time.sleep(0.5)

        be.pause(suspend)
        assert seen == [(0, 0)]  # the stop was acknowledged before the suspension
        # the ~25 poses the tracker sent during the 0.5 s were dropped, not taken as fresh
        assert be.source is not None and be.source.stats.discarded >= 10
        obs = be.step(u)  # nothing replayed: the commander starts again from standstill
        assert obs.applied is not None
        assert obs.applied[0, 0, 0] == pytest.approx(0.5 * 0.05, abs=D)  # accel_v × dt
        for _ in range(5):
            obs = be.step(u)
        assert obs.fresh.all() and emu.robots[0].speeds == (round(0.05 / D),) * 2
        s = be.summary()
        assert s["pauses"] == 1 and s["commands_expired"] == 0
        be.close()


@pytest.mark.realtime
def test_pause_refuses_to_suspend_when_a_stop_is_not_acknowledged():
    # reset takes 4 requests, each tick 2 (command, counters): the pause's stop is number 10
    with Emulator(1, transport="pty", faults=[Fault("silence", after=10)]) as emu:
        emu.robots[0].pose()
        be = backend(emu)
        be.reset()
        for _ in range(3):
            be.step(np.array([[[0.05, 0.0]]]))
        with pytest.raises(LinkError, match="did not acknowledge the stop; not suspending"):
            be.pause(lambda: pytest.fail("suspended with a robot that may be driving"))
        be.close()


def _free_udp_port() -> int:
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port
