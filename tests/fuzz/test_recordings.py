"""Generated and damaged recordings (`tests/fuzz/recording_child.py`: MCAP, ROS 1 bag,
rosbag2, JSON lines, CSV) read as `formctl evaluate` reads them give tracks or one-line
`FormctlError` problems, never a traceback, and never memory beyond a bound: the child runs
under RLIMIT_AS, with a fixed, derandomised budget; the figures are printed (``pytest -s``) and
checked here."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LIMIT = int(1.5 * 2**30)  # address space of the child [bytes]
EXAMPLES = 150  # per property; six properties
PROPERTIES = {
    "mcap mutated", "mcap chunks", "bag mutated", "rosbag2 mutated", "jsonl generated",
    "csv generated",
}  # fmt: skip


def test_generated_recordings_raise_only_formctl_errors_within_a_memory_bound():
    def cap() -> None:  # pragma: no cover - runs in the child
        resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))

    proc = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("recording_child.py")), str(EXAMPLES)],
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=cap,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    figures = json.loads(proc.stdout.splitlines()[-1])
    tried, outcomes = figures["tried"], figures["outcomes"]
    print(
        f"\nrecording fuzz: {tried}, {outcomes}, peak RSS {figures['max_rss_bytes'] / 1e6:.0f} MB"
    )
    assert figures["failures"] == [], "\n".join(figures["failures"])
    assert set(tried) == PROPERTIES and all(n >= EXAMPLES // 2 for n in tried.values()), tried
    # both outcomes reached: recordings read to tracks, and refused ones
    assert outcomes["tracks"] > 0 and outcomes["errors"] > 0, outcomes
    assert figures["max_rss_bytes"] < 400_000_000
