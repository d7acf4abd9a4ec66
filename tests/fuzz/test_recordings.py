"""Generated and damaged recordings (`tests/fuzz/recording_child.py`: MCAP, ROS 1 bag,
rosbag2, JSON lines, CSV) read as `formctl evaluate` reads them give tracks or one-line
`FormctlError` problems, never a traceback, and never memory beyond a bound: the child runs
under RLIMIT_AS, with a fixed, derandomised budget; the figures are printed (``pytest -s``) and
checked here."""

from __future__ import annotations

from .limited import run_child

#: Per property; six properties, "rosbag2 mutated" half of it (`recording_child`). These reach
#: the lines and branches of the readers that 150 each reach but two, both in the JSON lines
#: reader (coverage.py, measured).
EXAMPLES = 100
PROPERTIES = {
    "mcap mutated", "mcap chunks", "bag mutated", "rosbag2 mutated", "jsonl generated",
    "csv generated",
}  # fmt: skip
BUDGETS = {p: EXAMPLES for p in PROPERTIES} | {"rosbag2 mutated": EXAMPLES // 2}


def test_generated_recordings_raise_only_formctl_errors_within_a_memory_bound():
    figures = run_child("recording_child.py", EXAMPLES, timeout=600)
    tried, outcomes = figures["tried"], figures["outcomes"]
    print(
        f"\nrecording fuzz: {tried}, {outcomes}, peak RSS {figures['max_rss_bytes'] / 1e6:.0f} MB"
    )
    assert figures["failures"] == [], "\n".join(figures["failures"])
    assert set(tried) == PROPERTIES and all(tried[p] >= BUDGETS[p] // 2 for p in tried), tried
    # both outcomes reached: recordings read to tracks, and refused ones
    assert outcomes["tracks"] > 0 and outcomes["errors"] > 0, outcomes
    assert figures["max_rss_bytes"] < 400_000_000
