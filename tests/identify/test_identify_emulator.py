"""`formctl identify` on a `formctl drive` of the emulated e-pucks with a configured plant: the
loop as a lab runs it (`formctl emulate` in its own process, the link, the wheel commander,
integer wheel steps, the tracker's UDP frames, real time), identified to the plant the emulator
was given.

The plant: excite3's (50 Hz, its raised rate limits) with a 0.03 s link delay, a 0.05 s motor
lag and 15 % of the forward velocity lost (`formctl.plant.RobotPlant`, the simulator's terms on
the emulator's clock), no disturbance, a noiseless tracker at 200 Hz. The tolerances are the
done-when's: 10 % on τ and K, one control tick (0.02 s) on the delay, which here includes the
tracker frame's age and the link's own latency (measured over 25 s on a loaded 2-core machine:
0.04 s, τ 0.052 and 0.050 s, K_v 0.849, K_ω 1.000, R² 0.81 and 0.998). The emulator delays on
its own clock, not by whole ticks as the simulator does, so identify's delay is 0.03 s rounded
up to 2 ticks and the lag takes up what the rounding added: τ lies between 0.05 s less those
0.01 s and 0.05 s (0.0448–0.0500 s over sixteen drives on a quiet machine), each end within the
10 %. A 50 Hz tracker's frames
are up to a tick old, and later still when the machine is loaded: that age is lag to identify
(τ 0.057–0.060 s measured under load). The drive's ticks jitter against the frames, so the fit
averages velocity and prediction over 0.1 s (``--smooth``), which keeps the model exact; an R²
below 0.5 would say the fit explains little of the drive.
"""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from formctl.cli import app
from tests.cli.test_robots import FORMCTL, free_tcp_ports, free_udp_port
from tests.conftest import session_pose_key

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "formctl" / "scenarios" / "excite3.yaml")
PLANT = [
    "plant.command_delay=0.03",
    "plant.actuator_tau=0.05",
    "plant.efficiency=[{v: {bias: 0.85}}]",
    "disturbance.scale=0",
]
QUIET = ["sensing.noise_xy=0", "sensing.noise_psi=0"]

pytestmark = pytest.mark.realtime


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`formctl emulate excite3` with the plant in its own process (its robots and tracker on
    loopback), `formctl drive excite3` against it for 25 s."""
    session_pose_key()  # the key both processes find (made here, not by emulate)
    base, port = free_tcp_ports(3), free_udp_port()
    sets = [a for s in PLANT + QUIET for a in ("--set", s)]
    emu = subprocess.Popen(
        [FORMCTL, "emulate", SCENARIO, *sets, "--listen", f"socket://127.0.0.1:{base}",
         "--tracker", f"udp://127.0.0.1:{port}", "--tracker-rate", "200"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
    )  # fmt: skip
    out = tmp_path_factory.mktemp("drive")
    try:
        assert emu.stdout is not None
        for i in range(3):
            assert emu.stdout.readline().strip() == f"robot {i}: socket://127.0.0.1:{base + i}"
        args = ["drive", SCENARIO, "--out", str(out), "--no-plots", "--duration", "25",
                "--poses", f"udp://127.0.0.1:{port}"]  # fmt: skip
        for i in range(3):
            args += ["-p", f"socket://127.0.0.1:{base + i}"]
        result = CliRunner().invoke(app, args + [a for s in PLANT for a in ("--set", s)])
        emu.send_signal(signal.SIGINT)
        emu.communicate(timeout=20)
    finally:
        if emu.poll() is None:
            emu.kill()
            emu.wait()
    assert result.exit_code == 0, result.output
    (folder,) = (out / "excite3").iterdir()
    return folder


def test_the_emulated_plant_is_identified(drive: Path) -> None:
    result = CliRunner().invoke(
        app, ["identify", str(drive), "--smooth", "0.1", "--resamples", "50", "--json"]
    )
    assert result.exit_code == 0, result.output
    fit = json.loads(result.stdout)
    assert abs(fit["command_delay_s"]["value"] - 0.03) <= fit["dt"] + 1e-9
    rounded = fit["command_delay_s"]["value"] - 0.03  # the delay's rounding up to whole ticks
    assert 0.9 * (0.05 - rounded) <= fit["plant"]["actuator_tau"] <= 1.1 * 0.05
    ch = fit["channels"]
    assert ch["v"]["efficiency"]["value"] == pytest.approx(0.85, rel=0.1)
    assert ch["omega"]["efficiency"]["value"] == pytest.approx(1.0, rel=0.1)
    assert np.isfinite(ch["v"]["r2"]) and ch["v"]["r2"] > 0.5
