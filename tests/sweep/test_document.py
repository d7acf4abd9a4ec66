"""formctl.sweep.document: sweep.yaml dumped a chunk of values at a time is safe_dump's text."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from formctl.sweep import document


@pytest.fixture
def doc(base, spec_of):
    """A real sweep.yaml document (its base, provenance fields and all)."""
    return spec_of(base, "mu=0.01,0.1", "scale=0.5,1").document("2026-12-15T16:00:00+00:00")


@pytest.mark.parametrize("chunk", [1, 7, 10_000])
def test_long_axes_in_chunks_give_safe_dumps_text(doc, monkeypatch, chunk):
    monkeypatch.setattr(document, "CHUNK", chunk)
    n = 3 * chunk + 2
    mu = [float(f"{x:.12g}") for x in np.logspace(-4, 0, n)]
    doc["grid"] = {
        "controller.mu": mu,  # floats, 1.0e-04 style among them
        "time.dt": [0.01, 0.02],  # short: dumped with the document
        "formation.robots": list(range(n)),  # ints
        "controller.differentiator.kind": ["lowpass", "tracking"] * (n // 2),  # text: whole
        "controller.adaptive": [True, False, None] * (n // 3 + 1),
    }
    pieces = list(document.yaml_pieces(doc))
    assert "".join(pieces) == yaml.safe_dump(doc, sort_keys=False)
    assert len(pieces) > 1 and max(map(len, pieces)) < len("".join(pieces))
    assert yaml.safe_load("".join(pieces))["grid"]["controller.mu"] == mu


def test_a_document_without_long_axes_is_one_dump(doc):
    assert list(document.yaml_pieces(doc)) == [yaml.safe_dump(doc, sort_keys=False)]
