"""The fuzz suites' launcher: a child script under RLIMIT_AS, its figures read from its last line.

Each ``*_child.py`` runs its properties with a fixed, derandomised budget and prints one JSON
line (``tried``, ``failures``, ``max_rss_bytes`` from its own ``VmHWM``, and what else it counts).
A child that runs out of its address space fails as a non-zero exit, never as the test's own
MemoryError."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
LIMIT = int(1.5 * 2**30)  # address space of the child [bytes]


def run_child(script: str, examples: int, timeout: float = 300) -> dict[str, Any]:
    """Run ``tests/fuzz/<script>`` with ``examples`` per property under `LIMIT`; its figures."""

    def cap() -> None:  # pragma: no cover - runs in the child
        resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))

    proc = subprocess.run(
        [sys.executable, str(Path(__file__).with_name(script)), str(examples)],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=cap,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    figures: dict[str, Any] = json.loads(proc.stdout.splitlines()[-1])
    return figures
