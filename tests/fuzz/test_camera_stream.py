"""Generated camera streams (`tests/fuzz/camera_child.py`) read by `formctl track --stream`'s
reader give frames, an end or one-line `FormctlError` problems, never a traceback, and never
memory beyond a bound: the child runs under RLIMIT_AS, with a fixed, derandomised budget; the
figures are printed (``pytest -s``) and checked here."""

from __future__ import annotations

import pytest

from .limited import run_child

pytest.importorskip("cv2")

#: The streams tried: 200 reach every line of the reader and the frame source that 300 reach,
#: the capture clock going back included (two whole frames, the second stamped earlier);
#: coverage.py, measured.
EXAMPLES = 200


def test_generated_camera_streams_raise_only_formctl_errors_within_a_memory_bound():
    figures = run_child("camera_child.py", EXAMPLES)
    tried = figures["tried"]
    print(f"\ncamera stream fuzz: {tried}, peak RSS {figures['max_rss_bytes'] / 1e6:.0f} MB")
    assert figures["failures"] == [], "\n".join(figures["failures"])
    assert tried["streams"] >= EXAMPLES
    # Every outcome was reached: frames read, cut streams, refused headers.
    assert tried["frames"] > 0 and tried["faults"] > 0 and tried["errors"] > 0, tried
    assert figures["max_rss_bytes"] < 400_000_000
