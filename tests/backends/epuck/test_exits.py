"""Robots stop on every exit of `formctl drive`: one subprocess drive against the emulated
epuck3 robots per way out, and the last speed each robot received is (0, 0) in every case.

The ways out: the normal end, SIGINT, SIGTERM, SIGHUP, SIGQUIT (results kept, exit 130),
SIGTSTP (the robots stopped before the process is suspended; resumed, then interrupted),
SIGKILL and SIGSEGV (the guardian process stops them), an exception inside the loop (a bug:
exit 1) and a dropped link (exit 3).

Each case also measures the time from the event (the signal, or the last non-zero command the
robots received for the ways out the drive takes itself) to the zero command that each robot
kept; `test_every_way_out_stops_the_robots` prints it (``pytest -s``). The bound asserted is
the guardian's: 1 s (the issue's requirement) plus the drive's start-up of a Python process is
not counted, since the event is taken at the signal.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from formctl.backends.epuck.emulator import Emulator, Fault
from formctl.loop.runner import build_batch
from formctl.scenario import load_scenario

pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = str(ROOT / "formctl" / "scenarios" / "epuck3.yaml")

# formctl's own entry point, with an exception injected into the loop for the "exception" case
LAUNCHER = textwrap.dedent(
    """
    import sys
    if sys.argv[1] == "raise":
        from formctl.backends.epuck.backend import EpuckBackend
        step = EpuckBackend._step
        def broken(self, u):
            if self.tick >= 20:
                raise RuntimeError("a bug in the loop")
            return step(self, u)
        EpuckBackend._step = broken
    sys.argv = ["formctl", *sys.argv[2:]]
    from formctl.cli import main
    main()
    """
)

# case → (signal to send or None, how long the drive is planned [s], fault, expected exit code)
CASES = {
    "normal end": (None, 2, None, 0),
    "SIGINT": (signal.SIGINT, 20, None, 130),
    "SIGTERM": (signal.SIGTERM, 20, None, 130),
    "SIGHUP": (signal.SIGHUP, 20, None, 130),
    "SIGQUIT": (signal.SIGQUIT, 20, None, 130),
    "SIGTSTP": (signal.SIGTSTP, 20, None, 130),
    "SIGKILL": (signal.SIGKILL, 20, None, -signal.SIGKILL),
    "SIGSEGV": (signal.SIGSEGV, 20, None, -signal.SIGSEGV),
    "exception": (None, 20, None, 1),
    "dropped link": (None, 20, Fault("drop", robot=1, after=40), 3),
}

TABLE: dict[str, str] = {}


def _no_core() -> None:
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "?"


def _time_to_zero(emu: Emulator, since: float) -> float:
    """Seconds from ``since`` until the zero command each robot kept (the latest of them)."""
    worst = 0.0
    for r in emu.robots:
        hist = list(r.history)
        k = len(hist)
        while k > 0 and hist[k - 1][1:] == (0, 0):
            k -= 1
        assert k < len(hist), f"robot {r.index} ended at {hist[-1][1:]}"
        worst = max(worst, hist[k][0] - since)
    return worst


def _last_drive(emu: Emulator) -> float:
    """When any robot last received a non-zero command."""
    return max(t for r in emu.robots for t, left, right in r.history if (left, right) != (0, 0))


@pytest.fixture(autouse=True, scope="module")
def _print_table():
    yield
    if TABLE:
        print("\ncase → last speeds received, time from the event to zero")
        for case, line in TABLE.items():
            print(f"  {case:13s} {line}")


@pytest.mark.parametrize("case", list(CASES))
def test_every_way_out_stops_the_robots(case, tmp_path, wait_for):
    sig, duration, fault, code = CASES[case]
    s = load_scenario(SCENARIO)
    with Emulator(3, poses=build_batch([s]).initial[0], faults=[fault] if fault else []) as emu:
        cmd = [sys.executable, "-c", LAUNCHER, "raise" if case == "exception" else "-"]
        cmd += ["drive", SCENARIO, "--out", str(tmp_path), "--no-plots"]
        cmd += ["--duration", str(duration)] + [a for url in emu.urls for a in ("-p", url)]
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=tmp_path,
            env={**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "120"},
            process_group=0,  # its own job, as a shell would start it (SIGTSTP is not ignored)
            preexec_fn=_no_core,
        )
        try:
            if sig is not None:
                driving = wait_for(
                    lambda: proc.poll() is not None or all(r.frames >= 21 for r in emu.robots),
                    timeout=60,
                )
                assert driving and proc.poll() is None, proc.communicate(timeout=30)[0]
                assert any(r.speeds != (0, 0) for r in emu.robots)
                since = time.monotonic()
                proc.send_signal(sig)
                if sig == signal.SIGTSTP:
                    assert wait_for(lambda: _state(proc.pid) == "T", timeout=10)
                    # suspended: what each robot received last is a stop, and stays so
                    speeds = [r.speeds for r in emu.robots]
                    took = _time_to_zero(emu, since)
                    frames = [r.frames for r in emu.robots]
                    time.sleep(0.5)
                    assert [r.frames for r in emu.robots] == frames  # nothing while suspended
                    assert [r.speeds for r in emu.robots] == speeds == [(0, 0)] * 3
                    proc.send_signal(signal.SIGCONT)
                    # resumed through the staleness rules: driving again, from standstill
                    assert wait_for(
                        lambda: any(r.speeds != (0, 0) for r in emu.robots), timeout=10
                    ), "did not resume"
                    proc.send_signal(signal.SIGINT)
            output, _ = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        # the guardian acts after the process is gone: wait for the stop, not for a time
        assert wait_for(lambda: all(r.speeds == (0, 0) for r in emu.robots), timeout=5), output
        if sig != signal.SIGTSTP:
            took = _time_to_zero(emu, since if sig is not None else _last_drive(emu))
        last = [r.history[-1][1:] for r in emu.robots]
    assert proc.returncode == code, output
    assert last == [(0, 0)] * 3
    assert took < 1.0, f"{case}: {took:.3f} s to zero"
    if code == 130:  # results kept, marked with the signal that ended the drive
        (folder,) = (tmp_path / "epuck3").iterdir()
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["status"] == "interrupted"
        assert summary["signal"] == ("SIGINT" if sig == signal.SIGTSTP else sig.name)
        assert summary["robots"]["pauses"] == (1 if sig == signal.SIGTSTP else 0)
    TABLE[case] = f"exit {proc.returncode:4d}  last {last}  zero after {took * 1000:6.1f} ms"
