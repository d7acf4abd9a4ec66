"""Shared fixtures of the sweep tests: the short column3 base scenario and a spec builder."""

from __future__ import annotations

from pathlib import Path

import pytest

from formctl.scenario import load_scenario
from formctl.sweep.spec import build_spec

ROOT = Path(__file__).resolve().parents[2]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
SHORT = ["time.duration=6", "time.settle=3"]


@pytest.fixture(scope="module")
def source():
    """(scenario file, --set overrides) of the base scenario."""
    return COLUMN3, SHORT


@pytest.fixture(scope="module")
def base():
    return load_scenario(COLUMN3, SHORT)


@pytest.fixture
def spec_of():
    """build_spec(base, tokens, **kw) recording the base's source, as the CLI does."""

    def make(base, *tokens, **kw):
        kw.setdefault("source", {"file": str(COLUMN3), "set": SHORT})
        return build_spec(base, list(tokens), **kw)

    return make
