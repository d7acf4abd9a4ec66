"""How the report writes values, verdicts, criteria and links: every section formats through
here, and a metric's value with its unit through `formctl.results.schema.Metric.fmt`."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from formctl.report.doc import Badge, Content, Details, Link, Mono, Para, Table
from formctl.report.read.compare import MISSING
from formctl.report.read.entries import Entry, RunEntry, SweepEntry
from formctl.results.schema import JUDGED, GitState, Provenance, metric

#: The badge style of each verdict or state.
BADGE_KIND = {
    "PASS": "pass",
    "PARTIAL": "partial",
    "FAIL": "fail",
    "DIVERGED": "diverged",
    "INCOMPLETE": "incomplete",
    "INTERRUPTED": "incomplete",
    "UNREADABLE": "bad",
    "UNKNOWN": "bad",
    "UNVERIFIED": "bad",
}


def fmt(value: Any, unit: str = "") -> str:
    """4 significant digits and the unit; '—' for missing, NaN or infinite values."""
    if value is None or value is MISSING:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float | int):
        if value != value or value in (float("inf"), float("-inf")):
            return "—"
        return f"{value:.4g}{unit}"
    if isinstance(value, list | dict):
        return json.dumps(value, separators=(", ", ": "))
    return f"{value}{unit}"


def exact(value: Any) -> str:
    """A scenario value as written (full precision): '(absent)' for a field a run lacks."""
    if value is MISSING:
        return "(absent)"
    return value if isinstance(value, str) else json.dumps(value, ensure_ascii=False)


def factor(value: float | None) -> str:
    """An improvement factor: ``52.6×``; '—' when there is none."""
    return "—" if value is None else f"{value:.3g}×"


def diag(a: Any, bare: bool = False) -> str:
    """The diagonal of A [1/s] as ``diag(0.5, 0.5, 1.5)`` (``bare``: without ``diag()``)."""
    if isinstance(a, list) and len(a) == 3 and all(isinstance(x, int | float) for x in a):
        inner = ", ".join(f"{x:g}" for x in a)
        return inner if bare else f"diag({inner})"
    return fmt(a)


def criteria_text(c: Mapping[str, Any], named: bool = False) -> str:
    """The criteria of the `JUDGED` metrics: ``≤ 5 %, ≤ 0.01 m`` (``named``: each after the
    metric's label)."""
    parts = []
    for key, crit in JUDGED.items():
        m = metric(key)
        parts.append(f"{m.label + ' ' if named else ''}≤ {m.fmt(c.get(crit))}")
    return ", ".join(parts)


def badge(verdict: str, text: str | None = None) -> Badge:
    """A verdict or state as a coloured badge."""
    return Badge(text or verdict, BADGE_KIND.get(verdict, "info"))


def sweep_badge(s: SweepEntry) -> Content:
    """A sweep's verdict with what it counts: ``14/41 points pass`` (PASS only when all do,
    PARTIAL when some do, FAIL when none does), or the state of an unfinished sweep."""
    if s.state != "complete":
        return [badge(s.state.upper()), f" {s.reason}" if s.reason else ""]
    if s.n_pass is None or s.n_points is None:
        return badge(s.overall)
    return badge(s.overall, f"{s.overall} · {s.n_pass}/{s.n_points} points pass")


def variant_badge(e: RunEntry, variant: str) -> Content:
    """One variant's verdict: DIVERGED with the time, or the state of an unfinished run."""
    if variant not in e.variants:
        return "—"
    verdict = e.verdict(variant)
    if e.state != "complete":
        so_far = f" ({verdict.lower()} so far)" if verdict != "UNKNOWN" else ""
        return [badge(e.state.upper()), so_far]
    if verdict == "DIVERGED":
        at = e.variants[variant]["diverged_at_s"]
        return badge("DIVERGED", f"DIVERGED at {fmt(at, ' s')}" if at is not None else None)
    return badge(verdict)


def state_text(e: Entry) -> Content:
    """``complete`` (and which variants diverged when), or the state with its reason."""
    if isinstance(e, RunEntry) and e.state == "complete":
        div = [
            f"{n} diverged at {fmt(v['diverged_at_s'], ' s')}"
            for n, v in e.variants.items()
            if v["diverged"]
        ]
        return "complete" + (f"; {'; '.join(div)}" if div else "")
    if isinstance(e, SweepEntry) and e.state == "complete":
        return "complete" + (f"; {e.n_diverged} points diverged" if e.n_diverged else "")
    return f"{e.state}: {e.reason}" if e.reason else e.state


def rel(target: Path, out_dir: Path) -> str:
    """A link from the report folder to ``target`` (POSIX separators)."""
    return Path(os.path.relpath(target.resolve(), out_dir.resolve())).as_posix()


def links(path: Path, files: Sequence[str], out_dir: Path, linked: bool = True) -> Para:
    """``Data: a.csv, b.json — folder <path>``: small files embedded, larger ones by absolute
    ``file://`` URL (``linked``) or named with their size (`formctl.report.sections.thumbs`);
    ``out_dir`` is kept for callers."""
    from formctl.report.sections.thumbs import embeddable, file_url

    parts: list[Content] = ["Data: "]
    for i, f in enumerate(files):
        small = embeddable(path / f)
        link: Content
        if small:
            link = Link(f, file_url(path / f), *small)
        elif linked:
            link = Link(f, file_url(path / f))
        else:
            link = f"{f} ({_size(path / f)}, in the folder)"
        parts += [", " if i else "", link]
    parts += [" — folder ", Mono(str(path))]
    return Para(parts)


def _size(path: Path) -> str:
    """A file's size: ``2.4 MB``, ``310 kB``; ``?`` when it cannot be read."""
    try:
        n = path.stat().st_size
    except OSError:
        return "?"
    return f"{n / 1e6:.1f} MB" if n >= 1e6 else f"{n / 1e3:.0f} kB"


def provenance_block(p: Provenance | None) -> Details | None:
    """What produced a result (`formctl.results.schema.Provenance`), collapsed; None when the
    folder predates provenance."""
    if p is None:
        return None
    libs = ", ".join(f"{k} {v}" for k, v in p.libraries.items() if v)
    rows: list[list[Content]] = [["formctl", f"{p.formctl or '?'} · git {_commit(p.git)}"]]
    if "scenario_git" in p.model_fields_set:  # a run's or sweep's: the scenario file's repository
        rows.append(["scenario's repository", f"git {_commit(p.scenario_git)}"])
    rows += [
        ["command", Mono(p.command or "?")],
        ["started → finished", f"{p.started or '?'} → {p.finished or '?'}"],
        ["host", f"{p.host or '?'} · {p.platform or '?'}"],
        ["Python, libraries", f"Python {p.python or '?'}; {libs}"],
    ]
    return Details("Provenance: what produced this result", [Table([], rows, css="facts")])


def _commit(git: GitState | None) -> str:
    """``0123456789ab (uncommitted changes)``, or ``—`` outside a repository."""
    if git is None or not git.commit:
        return "—"
    return git.commit[:12] + (" (uncommitted changes)" if git.dirty else "")


def label_paras(name: str | None, tags: Sequence[str] | None, note: str | None) -> list[Para]:
    """A run's or sweep's ``--name`` and ``--tag`` in one paragraph, its ``--note`` in another
    (none for what was not given)."""
    said = ([f"“{name}”"] if name else []) + ([f"tags: {', '.join(tags)}"] if tags else [])
    return ([Para(" · ".join(said))] if said else []) + ([Para(f"Note: {note}")] if note else [])
