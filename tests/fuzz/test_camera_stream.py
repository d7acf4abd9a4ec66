"""Generated camera streams (`tests/fuzz/camera_child.py`) read by `formctl track --stream`'s
reader give frames, an end or one-line `FormctlError` problems, never a traceback, and never
memory beyond a bound: the child runs under RLIMIT_AS, with a fixed, derandomised budget; the
figures are printed (``pytest -s``) and checked here."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("cv2")

ROOT = Path(__file__).resolve().parents[2]
LIMIT = int(1.5 * 2**30)  # address space of the child [bytes]
EXAMPLES = 300


def test_generated_camera_streams_raise_only_formctl_errors_within_a_memory_bound():
    def cap() -> None:  # pragma: no cover - runs in the child
        resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))

    proc = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("camera_child.py")), str(EXAMPLES)],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=cap,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    figures = json.loads(proc.stdout.splitlines()[-1])
    tried = figures["tried"]
    print(f"\ncamera stream fuzz: {tried}, peak RSS {figures['max_rss_bytes'] / 1e6:.0f} MB")
    assert figures["failures"] == [], "\n".join(figures["failures"])
    assert tried["streams"] >= EXAMPLES
    # Every outcome was reached: frames read, cut streams, refused headers.
    assert tried["frames"] > 0 and tried["faults"] > 0 and tried["errors"] > 0, tried
    assert figures["max_rss_bytes"] < 400_000_000
