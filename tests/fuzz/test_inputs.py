"""Fuzzing that stays: generated scenario texts and structures, ``--set``
assignments, sweep grids and ledger lines give a value or a `FormctlError` of one-line
problems (exit 2 through the CLI), never a traceback, never memory beyond a bound.

The properties (`tests/fuzz/inputs_child.py`) run in one child process under RLIMIT_AS, with a
fixed, derandomised budget; the figures are printed (``pytest -s``) and checked here.
"""

from __future__ import annotations

from .limited import run_child

EXAMPLES = 150  # per property; five properties, "ledger lines" half of it (`inputs_child`)
PROPERTIES = {"scenario text", "scenario structure", "--set", "sweep grid", "ledger lines"}
BUDGETS = {p: EXAMPLES for p in PROPERTIES} | {"ledger lines": EXAMPLES // 2}


def test_generated_inputs_raise_only_formctl_errors_within_a_memory_bound():
    figures = run_child("inputs_child.py", EXAMPLES)
    print(f"\nfuzz figures: {figures['tried']}, peak RSS {figures['max_rss_bytes'] / 1e6:.0f} MB")
    assert figures["failures"] == [], "\n".join(figures["failures"])
    tried = figures["tried"]
    assert set(tried) == PROPERTIES
    assert all(tried[p] >= BUDGETS[p] // 2 for p in tried), tried
    assert figures["max_rss_bytes"] < 800_000_000
