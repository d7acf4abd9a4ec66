"""The folders `formctl list` finds: runs, sweeps, evaluations and drives under a results root,
each known from its ``summary.json`` alone.

A folder is a candidate when it holds ``summary.json``, ``INCOMPLETE``, ``scenario.yaml`` or
``sweep.yaml``; its `Listed` row comes from ``summary.json`` (at most
`~formctl.report.read.files.MAX_DOCUMENT_BYTES`, through `json_file`), nothing else is read.
A folder whose summary is missing, too large, not JSON or not an object is listed as damaged,
with the reason; the walk never fails on one. The kind: a sweep (``grid``/``sweep_dir``), else
by ``backend``: ``recording`` → evaluate, ``robots`` → drive, otherwise run.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

from formctl.report.read.files import json_file, present, stamp_time
from formctl.report.read.select import parse_since
from formctl.results.store import INCOMPLETE, SUMMARY

#: Files that make a folder one `find` lists (summary.json first: the one it reads).
MARKERS = (SUMMARY, INCOMPLETE, "scenario.yaml", "sweep.yaml")
#: How deep below the root folders are looked for (results/sweeps/<label>/<stamp> is 3).
MAX_DEPTH = 4
#: The kind of a run folder by its summary's ``backend``.
KIND_OF_BACKEND = {"recording": "evaluate", "robots": "drive"}


@dataclass
class Listed:
    """One folder: its kind (run | sweep | evaluate | drive | damaged), when it was made (local
    time), scenario, label and state; ``reason`` says why a damaged one cannot be read."""

    path: Path
    kind: str
    created: datetime | None
    scenario: str = ""
    name: str | None = None
    tags: list[str] = field(default_factory=list)
    note: str | None = None
    status: str = ""
    verdict: str = ""
    reason: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path), "kind": self.kind,
            "created": None if self.created is None else self.created.isoformat(),
            "scenario": self.scenario, "name": self.name, "tags": self.tags, "note": self.note,
            "status": self.status, "verdict": self.verdict, "reason": self.reason,
        }  # fmt: skip


def folders(root: Path) -> Iterator[Path]:
    """Every candidate folder under ``root`` (module docstring), in name order; hidden folders
    and those below a candidate are skipped, links are not followed."""

    def walk(d: Path, depth: int) -> Iterator[Path]:
        if any(present(d / m) for m in MARKERS):
            yield d
            return
        if depth >= MAX_DEPTH:
            return
        try:
            subs = sorted(p for p in d.iterdir() if not p.name.startswith("."))
        except OSError:
            return
        for s in subs:
            if s.is_dir() and not s.is_symlink():
                yield from walk(s, depth + 1)

    yield from walk(root, 0)


def _local(value: Any, folder: Path) -> datetime | None:
    """``created`` (ISO, with its zone) as a local naive time, else the folder name's stamp."""
    if isinstance(value, str):
        try:
            t = datetime.fromisoformat(value)
        except ValueError:
            t = None
        if t is not None:
            return t.astimezone().replace(tzinfo=None) if t.tzinfo else t
    return stamp_time(folder.name)


def _text(value: Any) -> str | None:
    return value if isinstance(value, str) else None


def _verdict(doc: dict[str, Any]) -> str:
    """PASS | FAIL | DIVERGED of a run's first variant; ``done/total runs`` of a sweep."""
    if "grid" in doc or "sweep_dir" in doc:
        done, total = doc.get("runs_done"), doc.get("runs_total")
        return f"{done}/{total} runs" if isinstance(done, int) and isinstance(total, int) else ""
    variants = doc.get("variants")
    if not isinstance(variants, dict) or not variants:
        return ""
    first = next(iter(variants.values()))
    if not isinstance(first, dict):
        return ""
    if first.get("diverged"):
        return "DIVERGED"
    passed = first.get("pass")
    return "UNVERIFIED" if not isinstance(passed, bool) else "PASS" if passed else "FAIL"


def read(folder: Path) -> Listed:
    """The row of one candidate folder (a damaged one with its reason)."""
    doc, why = json_file(folder / SUMMARY)
    if doc is None or not isinstance(doc, dict):
        reason = why or f"{SUMMARY}: not a JSON object"
        if present(folder / INCOMPLETE):
            reason += " (marked INCOMPLETE)"
        return Listed(folder, "damaged", stamp_time(folder.name), reason=reason)
    sweep = "grid" in doc or "sweep_dir" in doc
    backend = doc.get("backend")
    kind = "sweep" if sweep else KIND_OF_BACKEND.get(backend if isinstance(backend, str) else "")
    tags = doc.get("tags")
    return Listed(
        folder,
        kind or "run",
        _local(doc.get("created"), folder),
        scenario=_text(doc.get("scenario")) or "",
        name=_text(doc.get("name")),
        tags=[t for t in tags if isinstance(t, str)] if isinstance(tags, list) else [],
        note=_text(doc.get("note")),
        status=_text(doc.get("status")) or "",
        verdict=_verdict(doc),
    )


def parse_until(text: str, now: datetime | None = None) -> datetime:
    """``--until`` like ``--since`` (`parse_since`); a date alone means up to the end of it."""
    t = parse_since(text, now)
    plain = len(text.strip()) == 10  # 2026-12-01: the whole day
    return t + timedelta(days=1) - timedelta(microseconds=1) if plain else t


def find(
    root: Path,
    name: str | None = None,
    tags: Sequence[str] = (),
    scenario: str | None = None,
    since: datetime | None = None,
    until: datetime | None = None,
) -> list[Listed]:
    """The folders under ``root`` that pass every filter given, newest first: ``name`` a part
    of the run's name (any case), every one of ``tags``, ``scenario`` the scenario's name,
    made within ``since`` … ``until``. A damaged folder is kept when the filters it can be
    judged by (its parent folder's name for the scenario, its stamp for the time) pass, and
    never by name or tag."""
    rows = [read(f) for f in folders(root)]
    kept = []
    for r in rows:
        if name is not None and (r.name is None or name.lower() not in r.name.lower()):
            continue
        if any(t not in r.tags for t in tags):
            continue
        if scenario is not None and (r.scenario or r.path.parent.name) != scenario:
            continue
        if (since is not None or until is not None) and r.created is None:
            continue
        if since is not None and r.created is not None and r.created < since:
            continue
        if until is not None and r.created is not None and r.created > until:
            continue
        kept.append(r)
    kept.sort(key=lambda r: (r.created or datetime.min, str(r.path)), reverse=True)
    return kept
