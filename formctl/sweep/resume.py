"""Resuming a sweep: its folder's ``sweep.yaml`` read back and checked (`load_document`), and the
spec it means with what the command line adds (`resume_spec`), refused when its fingerprint
differs from the folder's (`formctl.sweep.spec.SweepSpec.fingerprint`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from formctl.errors import InputError, ScenarioError
from formctl.results.store import ResultFolder
from formctl.scenario import load_scenario
from formctl.scenario.reader import load_bounded
from formctl.scenario.source import read_text_bounded
from formctl.sweep.edge import CRITERIA, EdgeSearch
from formctl.sweep.grid import resolve_param
from formctl.sweep.spec import DEFAULT_BATCH, SWEEP_YAML, SweepSpec, build_spec

#: Largest sweep.yaml [bytes] and YAML nodes: formctl writes the base and the grid there.
DOC_BYTES = 64 << 20
DOC_NODES = 10_000_000


def load_document(path: str | Path) -> tuple[ResultFolder, dict[str, Any]]:
    """An existing sweep folder and its sweep.yaml (for ``--resume``), its fields checked."""
    p = Path(path)
    doc_path = p / SWEEP_YAML
    if not p.is_dir():
        raise InputError(f"--resume {path}: no such folder")
    if not doc_path.exists():
        raise InputError(f"--resume {path}: not a sweep folder (no {SWEEP_YAML})")
    text = read_text_bounded(doc_path, "sweep document", DOC_BYTES)
    try:
        doc, _, _ = load_bounded(text, str(doc_path), DOC_BYTES, DOC_NODES)
    except ScenarioError as exc:
        raise InputError(
            f"--resume {path}: {SWEEP_YAML} is unreadable: {exc.problems[0]}"
        ) from None
    need = {"base", "grid", "seeds", "baseline", "fingerprint"}
    if not isinstance(doc, dict) or not need <= set(doc):
        raise InputError(f"--resume {path}: {SWEEP_YAML} lacks {', '.join(sorted(need))}")
    problem = _document_problem(doc)
    if problem:
        raise InputError(f"--resume {path}: {SWEEP_YAML}: {problem}")
    return ResultFolder(p), doc


def _document_problem(doc: dict[str, Any]) -> str | None:
    """What is wrong with the types of a sweep.yaml, or None."""
    grid, seeds, source = doc["grid"], doc["seeds"], doc.get("source")
    if not isinstance(doc["base"], dict):
        return "base: expected the scenario mapping"
    if not isinstance(grid, dict) or not (grid or "edge" in doc):
        return f"grid: expected a mapping of fields to value lists, got {grid!r:.40}"
    for k, v in grid.items():
        if not isinstance(k, str) or not isinstance(v, list) or not v:
            return f"grid.{k}: expected a non-empty list of values"
    if not isinstance(seeds, list) or not seeds or not all(_is_int(x) for x in seeds):
        return f"seeds: expected a list of integers, got {seeds!r:.40}"
    if not isinstance(doc["baseline"], bool):
        return f"baseline: expected true or false, got {doc['baseline']!r:.40}"
    if not isinstance(doc["fingerprint"], str):
        return "fingerprint: expected a string"
    size = doc.get("batch_size", DEFAULT_BATCH)
    if not _is_int(size) or size < 1:
        return f"batch_size: expected a whole number ≥ 1, got {size!r:.40}"
    if source is not None:
        if not isinstance(source, dict):
            return "source: expected a mapping"
        if not isinstance(source.get("file"), str | None):
            return "source.file: expected a path"
        sets = source.get("set") or []
        if not isinstance(sets, list) or not all(isinstance(x, str) for x in sets):
            return "source.set: expected a list of dotted.key=value strings"
    for key in ("name", "note"):
        if not isinstance(doc.get(key, ""), str):
            return f"{key}: expected a text"
    tags = doc.get("tags", [])
    if not isinstance(tags, list) or not all(isinstance(x, str) for x in tags):
        return "tags: expected a list of texts"
    return None


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _first_difference(a: Any, b: Any, where: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{where}.{k}" if where else str(k))
    return f"{where or 'value'}: {a!r} there, {b!r} now"


def resume_spec(
    path: str | Path,
    scenario: str | Path | None = None,
    sets: Sequence[str] | None = None,
    tokens: Sequence[str] = (),
    values: str | None = None,
    seeds: int | None = None,
    baseline: bool | None = None,
) -> tuple[SweepSpec, ResultFolder, dict[str, Any]]:
    """The spec of a sweep to resume, checked against the folder's fingerprint.

    What is not given is taken from the folder: the scenario is re-read from the recorded file
    with the recorded ``--set`` overrides (so an edited file is noticed), parameters named
    without values take the recorded ones, seeds and baseline the recorded ones.
    """
    folder, doc = load_document(path)
    source = dict(doc.get("source") or {"file": None, "set": []})
    if scenario is None and not sets:
        file = source.get("file")
        if file is not None and not Path(file).exists():
            raise InputError(f"--resume {path}: its scenario {file} is gone; pass --scenario")
        base = load_scenario(file, list(source.get("set") or []))
    else:
        source = {"file": None if scenario is None else str(scenario), "set": list(sets or [])}
        base = load_scenario(scenario, list(sets or []))
    stored_grid = {str(k): list(v) for k, v in dict(doc["grid"]).items()}
    edge = None
    if "edge" in doc:
        try:
            edge = EdgeSearch.from_document(doc["edge"])
        except InputError as exc:
            raise InputError(f"--resume {path}: {SWEEP_YAML}: {exc.problems[0]}") from None
        tokens = [
            t
            for t in tokens
            if t.strip() not in CRITERIA and resolve_param(t.partition("=")[0]) != edge.param
        ]
    spec = build_spec(
        base,
        list(tokens) or list(stored_grid),
        values,
        seeds=len(doc["seeds"]) if seeds is None else seeds,
        baseline=bool(doc["baseline"]) if baseline is None else baseline,
        batch_size=int(doc.get("batch_size", DEFAULT_BATCH)),
        yes=True,
        source=source,
        stored_grid=stored_grid if not values else None,
        edge=edge,
    )
    if spec.fingerprint != doc["fingerprint"]:
        before = {k: doc[k] for k in ("base", "grid", "seeds", "baseline", "edge") if k in doc}
        change = _first_difference(before, spec.identity())
        raise InputError(
            f"--resume {path}: the sweep there differs ({change}); "
            "refusing to mix results — start a new sweep instead"
        )
    spec.named = {k: doc[k] for k in ("name", "tags", "note") if k in doc}
    return spec, folder, doc
