"""The report page (``formctl report``): its header, the index tables of runs, sweeps and
unreadable folders, then a section per run and per sweep."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

import formctl
from formctl.report.doc import Block, Content, Heading, Link, Mono, Para, Table
from formctl.report.read.entries import Entry, RunEntry, SweepEntry
from formctl.report.read.index import key_params
from formctl.report.sections.run import run_section
from formctl.report.sections.sweep import best_text, grid_text, interval_text, sweep_section
from formctl.report.sections.text import (
    badge,
    criteria_text,
    diag,
    factor,
    fmt,
    sweep_badge,
    variant_badge,
)
from formctl.report.sections.thumbs import LINK_NOTE, SELF_CONTAINED_NOTE
from formctl.results.schema import default_criteria

RUN_COLUMNS = [
    "run",
    "date",
    "backend",
    "μ [s]",
    "diag A [1/s]",
    "dt [s]",
    "|m_v| / |m_ω| max [m/s, rad/s]",
    "form. err. max with / without Θ [%]",
    "path dev. max with / without Θ [m]",
    "improvement path / form.",
    "verdict with / without Θ (or state)",
]
SWEEP_COLUMNS = [
    "sweep",
    "date",
    "grid",
    "points × seeds",
    "points diverged",
    "stable interval",
    "best",
    "verdict with Θ (or state)",
]


def _run_row(e: RunEntry) -> list[Content]:
    kp = key_params(e)
    # "with Θ": the adaptive variant, or the run's only judged one when it has no adaptive and
    # is no baseline (a recording judged by `formctl evaluate`, variant ``recording``)
    main = e.main_variant or ""
    a = e.variants.get(main, {}) if main != "baseline" else {}
    b = e.variants.get("baseline", {})
    imp = e.improvement()
    # a diverged variant's metrics cover only the ticks before it diverged: not shown
    shown = [{} if v.get("diverged") else v for v in (a, b)]
    fe = [fmt(v.get("formation_error_max_pct")) for v in shown]
    dev = [fmt(v.get("path_deviation_max_m")) for v in shown]
    if e.state == "complete":
        verdict: Content = [variant_badge(e, e.main_variant or "")]
        if b and e.main_variant != "baseline":
            verdict = [
                variant_badge(e, e.main_variant or ""),
                " / ",
                variant_badge(e, "baseline"),
            ]
    else:
        verdict = [badge(e.state.upper()), f" {e.reason}" if e.reason else ""]
    if e.criteria and any(e.criteria.get(k) != v for k, v in default_criteria().items()):
        verdict = [verdict, f" (own criteria: {criteria_text(e.criteria)})"]
    return [
        Link(e.name, f"#{e.anchor}"),
        e.created.strftime("%Y-%m-%d %H:%M") if e.created else "—",
        e.backend or "—",
        fmt(kp["mu"]),
        diag(kp["A_diag"], bare=True),
        fmt(kp["dt"]),
        f"{fmt(kp['m_v_max'])} / {fmt(kp['m_omega_max'])}",
        f"{fe[0]} / {fe[1]}",
        f"{dev[0]} / {dev[1]}",
        f"{factor(imp['path_deviation'])} / {factor(imp['formation_error'])}",
        verdict,
    ]


def _sweep_row(sw: SweepEntry) -> list[Content]:
    verdict = sweep_badge(sw)
    return [
        Link(sw.name, f"#{sw.anchor}"),
        sw.created.strftime("%Y-%m-%d %H:%M") if sw.created else "—",
        grid_text(sw),
        f"{fmt(sw.n_points)} × {fmt(sw.n_seeds)}",
        fmt(sw.n_diverged),
        interval_text(sw),
        best_text(sw),
        verdict,
    ]


def index_blocks(entries: Sequence[Entry]) -> list[Block]:
    """The three index tables (runs, sweeps, unreadable folders), newest first."""
    runs = [e for e in entries if isinstance(e, RunEntry) and e.state != "unreadable"]
    sweeps = [e for e in entries if isinstance(e, SweepEntry) and e.state != "unreadable"]
    bad = [e for e in entries if e.state == "unreadable"]
    blocks: list[Block] = [Heading(2, f"Runs ({len(runs)})", "runs")]
    if runs:
        blocks.append(
            Table(
                RUN_COLUMNS,
                [_run_row(e) for e in runs],
                anchor="verdicts",
                numeric={3, 5, 6, 7, 8, 9},
                css="index",
            )
        )
    else:
        blocks.append(Para("No run folders found.", "muted"))
    blocks.append(Heading(2, f"Sweeps ({len(sweeps)})", "sweeps-index"))
    if sweeps:
        blocks.append(
            Table(
                SWEEP_COLUMNS,
                [_sweep_row(sw) for sw in sweeps],
                anchor="sweeps",
                numeric={3, 4},
                css="index loose",
            )
        )
    else:
        blocks.append(Para("No sweep folders found.", "muted"))
    if bad:
        blocks.append(Heading(2, f"Folders that could not be read ({len(bad)})", "unreadable"))
        blocks.append(
            Table(
                ["folder", "looks like", "reason"],
                [[Mono(str(e.path)), e.kind, e.reason] for e in bad],
                anchor="unreadable-table",
            )
        )
    return blocks


def _n(k: int, word: str) -> str:
    return f"{k} {word}{'' if k == 1 else 's'}"


def _roots(roots: Sequence[Path]) -> list[Content]:
    out: list[Content] = []
    for i, r in enumerate(roots):
        out += [", " if i else "", Mono(str(r))]
    return out


def report_blocks(
    entries: Sequence[Entry],
    roots: Sequence[Path],
    out_dir: Path,
    title: str,
    generated: datetime,
    regenerate: bool = True,
    selection: str = "",
    linked: bool = True,
) -> list[Block]:
    """The whole report: header, index, a section per run and per sweep. ``generated``: the
    time it says it was generated (`formctl.report.read.index.generated_at`); ``selection``: the
    filters that chose the folders (``--since``, ``--last``, ``--scenario``), said on top;
    ``linked``: a page linked to the results folders, else one that needs no other file
    (`formctl.report.sections.thumbs`)."""
    runs = [e for e in entries if isinstance(e, RunEntry) and e.state != "unreadable"]
    sweeps = [e for e in entries if isinstance(e, SweepEntry) and e.state != "unreadable"]
    passing = sum(1 for e in runs if e.overall == "PASS")
    blocks: list[Block] = [
        Heading(1, title),
        Para(
            [
                f"Generated {generated:%Y-%m-%d %H:%M} by formctl {formctl.__version__} from ",
                *_roots(roots),
                f" — {_n(len(runs), 'run')} ({passing} pass), "
                f"{_n(len(sweeps), 'sweep')}, {len(entries) - len(runs) - len(sweeps)} unreadable. "
                "Rebuild at any time with ",
                Mono("formctl report"),
                ".",
            ],
            "muted",
        ),
        Para(
            "Each verdict is against the run's own criteria in the steady regime (t ≥ settle): "
            "the paper claims, with the tuned Θ, a formation error within 5 % of the 0.2 m "
            "spacing and a path deviation ≤ 0.01 m, against ~0.05 m without Θ. Improvement = "
            "baseline / adaptive of the max path deviation and max formation error."
        ),
        Para(LINK_NOTE if linked else SELF_CONTAINED_NOTE, "muted"),
    ]
    if selection:
        blocks.insert(2, Para(f"Selected: {selection}.", "muted"))
    blocks += index_blocks(entries)
    if runs:
        blocks.append(Heading(2, "Run details", "run-details"))
        blocks += [run_section(e, out_dir, regenerate, linked) for e in runs]
    if sweeps:
        blocks.append(Heading(2, "Sweep details", "sweep-details"))
        blocks += [sweep_section(s, out_dir, linked) for s in sweeps]
    return blocks
