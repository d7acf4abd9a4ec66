"""`formctl drive` against `formctl emulate` with the scenario's plant is the experiment that
`formctl run` simulates at the drive's rate: epuck3-real (20 Hz, link and camera delay, whole
wheel steps, motor lag) driven for 6 s on the emulated robots and simulated for 6 s give the
same path deviation within 1.5×.

Like with like: the pose noise is off (a drive's metrics are computed on the *measured* poses,
a simulation's on the true ones, so noise would count in one and not the other), and the
formation error is not compared: the drive measures each robot with the delayed camera against
a reference planned from the same delayed poses, which hides the lag that the simulation's
true poses show. The path deviation, a distance from a fixed lane, is the same either way."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest

from formctl.backends.epuck.emulator import Emulator, TrackerConfig
from formctl.disturbance import Disturbance
from formctl.experiments.drive import drive_experiment
from formctl.loop.runner import build_batch, simulate
from formctl.plant import RobotPlant
from formctl.scenario import load_scenario

pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[2]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_drive_on_the_emulated_plant_agrees_with_the_simulated_plant(tmp_path, stopped):
    port = _free_udp_port()
    sets = [
        "time.duration=6",
        "time.settle=3",
        "sensing.noise_xy=0",
        "sensing.noise_psi=0",
        f"drive.poses=udp://127.0.0.1:{port}",
    ]
    s = load_scenario(ROOT / "formctl" / "scenarios" / "epuck3-real.yaml", sets)
    n = s.formation.robots
    dist = Disturbance.build([s.disturbance], n)
    tracker = TrackerConfig(
        port=port,
        rate=100.0,  # frames within 10 ms of tick time, as the simulator takes one each tick
        noise_xy=s.sensing.noise_xy,
        noise_psi=s.sensing.noise_psi,
        ids=[s.robot(i).tracker_id or i for i in range(n)],
        delay=s.plant.pose_delay,
    )
    emu = Emulator(
        n,
        poses=build_batch([s]).initial[0],
        disturbance=lambda t: dist(np.asarray(t))[0],
        tracker=tracker,
        plants=[RobotPlant(s, i) for i in range(n)],
    )
    with emu:
        out = drive_experiment(s, s.drive, emu.urls, tmp_path, plots=False)
        assert stopped(emu)
    assert out.failure is None and out.ticks == 120
    driven = out.summary["variants"]["adaptive"]
    simulated = simulate([s], keep=False).summary()[0]
    assert not driven["diverged"] and not simulated["diverged"]
    for key in ("path_deviation_rms_m", "path_deviation_max_m"):
        ratio = driven[key] / simulated[key]
        assert 1 / 1.5 <= ratio <= 1.5, (key, driven[key], simulated[key])
