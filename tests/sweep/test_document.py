"""formctl.sweep.document: sweep.yaml dumped a chunk of values at a time is safe_dump's text."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from formctl.scenario.reader import SAFE_LOADER
from formctl.sweep import document


@pytest.fixture
def doc(base, spec_of):
    """A real sweep.yaml document (its base, provenance fields and all)."""
    return spec_of(base, "mu=0.01,0.1", "scale=0.5,1").document("2026-12-15T16:00:00+00:00")


@pytest.mark.parametrize("chunk", [1, 7, document.CHUNK])
def test_long_axes_in_chunks_give_safe_dumps_text(doc, monkeypatch, chunk):
    """Three whole chunks and a part of one for the small chunks; at formctl's own chunk size one
    whole chunk and a part (the joins are the small chunks' to check; this one checks the
    production size, at a third of the pure-Python safe_dump that three chunks cost)."""
    monkeypatch.setattr(document, "CHUNK", chunk)
    monkeypatch.setattr(document, "LONG", min(chunk, document.LONG))
    n = (3 if chunk < document.CHUNK else 1) * chunk + 2
    mu = [float(f"{x:.12g}") for x in np.logspace(-4, 0, n)]
    mu[:4] = [1e-300, 5e-324, 1.7976931348623157e308, -0.0]  # extremes: libyaml writes them too
    doc["grid"] = {
        "controller.mu": mu,  # floats, 1.0e-04 style among them
        "time.dt": [0.01, 0.02],  # short: dumped with the document
        "formation.robots": list(range(n)),  # ints
        "controller.differentiator.kind": ["lowpass", "tracking"] * document.LONG,  # text: whole
        "controller.adaptive": [True, False, None] * (n // 3 + 1),
    }
    pieces = list(document.yaml_pieces(doc))
    assert "".join(pieces) == yaml.safe_dump(doc, sort_keys=False)
    assert len(pieces) > 1 and max(map(len, pieces)) < len("".join(pieces))
    # read back as formctl reads YAML: safe_load's constructor on libyaml's parser
    assert yaml.load("".join(pieces), Loader=SAFE_LOADER)["grid"]["controller.mu"] == mu


def test_libyaml_writes_pythons_text_for_plain_values():
    """The emitter of the long axes (libyaml's, where PyYAML has it) writes what safe_dump's
    pure-Python one writes, for every kind of plain value, so sweep.yaml's bytes do not depend
    on how PyYAML was built."""
    rng = np.random.default_rng(0)
    values = (rng.standard_normal(2000) * 10.0 ** rng.integers(-300, 300, 2000)).tolist()
    values += [0.0, -0.0, float("nan"), float("inf"), -float("inf"), 1, -7, 10**30, True, None]
    values += np.logspace(-4, 0, 1000).tolist()
    assert yaml.dump(values, Dumper=document._DUMPER) == yaml.safe_dump(values)


def test_a_document_without_long_axes_is_one_dump(doc):
    assert list(document.yaml_pieces(doc)) == [yaml.safe_dump(doc, sort_keys=False)]
