"""Hypothesis over tracker pose datagrams and lines: random bytes,
random JSON, JSON nested up to MAX_MESSAGE / 2 deep and well-formed messages never make the
parser raise anything but its own rejection (`MessageError`), never make a source raise, and
stay within a memory bound.

The properties (`tests/fuzz/pose_props.py`) run in a child process under RLIMIT_AS = 1.5 GiB
and a timeout, so an input that ate memory would end that process, not the machine; the child
reports what it tried and the resident memory its inputs took above its loaded base. Budget:
100 examples per property (Hypothesis's default), derandomized (deterministic in CI): they reach
every line and branch of the parser and the sources that 300 reach (coverage.py, measured).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LIMIT = 1536 * 2**20  # bytes of address space for the child
EXAMPLES = 100  # per property; five properties
PEAK_MIB = 300  # resident memory the child may reach: ~170 MiB of imports, the rest inputs
INPUT_MIB = 130  # of it, what the inputs may take above the child's loaded, warmed-up base


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))


def test_no_pose_message_raises_or_eats_memory():
    proc = subprocess.run(
        [sys.executable, "-m", "tests.fuzz.pose_props"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT), "POSE_FUZZ_EXAMPLES": str(EXAMPLES)},
        preexec_fn=_limit,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    print("\npose fuzzing:", report)
    assert report["failures"] == 0, report["tracebacks"]
    assert set(report["tried"]) == {
        "random bytes", "random JSON", "nested JSON", "well-formed", "sources",
    }  # fmt: skip
    assert min(report["tried"].values()) >= EXAMPLES  # each property really ran
    if report["input_mib"] is None:  # no way to reset the peak here: the whole process's
        assert report["peak_mib"] < PEAK_MIB
    else:  # the inputs' own share, whatever loading the parser took on this machine
        assert report["input_mib"] < INPUT_MIB
