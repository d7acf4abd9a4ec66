"""The comparison page (``formctl report --compare``): the runs, the scenario fields that
differ, the `formctl.results.schema.TABLE` metrics side by side per variant, the improvement
factors and the overlaid trajectories and deviations."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import pandas as pd

import formctl
from formctl.errors import FormctlError
from formctl.report.doc import Block, Content, Figure, Heading, Link, Mono, Para, Table
from formctl.report.read.compare import Comparison
from formctl.report.read.entries import IMPROVEMENT
from formctl.report.sections.text import exact, factor, rel, state_text, variant_badge
from formctl.results.schema import TABLE, default_criteria, metric

#: The columns of timeseries.csv the overlays read.
OVERLAY_COLUMNS = ["t", "variant", "robot", "x", "y", "formation_error", "path_deviation"]


_TITLES = {
    "adaptive": "with Θ (adaptive)",
    "integral": "with integral action (integral)",
    "baseline": "without Θ (baseline)",
}


def _metrics_tables(c: Comparison) -> list[Block]:
    blocks: list[Block] = []
    for variant in ("adaptive", "integral", "baseline"):
        if not any(variant in e.variants for e in c.runs):
            continue
        rows: list[list[Content]] = [
            [m.label, *[m.fmt(e.variants.get(variant, {}).get(m.key)) for e in c.runs]]
            for m in TABLE
        ]
        rows.append(["verdict", *[variant_badge(e, variant) for e in c.runs]])
        title = _TITLES[variant]
        blocks += [
            Heading(2, f"Metrics {title}", f"metrics-{variant}"),
            Table(["metric", *c.labels], rows, numeric=set(range(1, len(c.runs) + 1))),
        ]
    imp = [e.improvement() for e in c.runs]
    blocks.append(
        Table(
            ["improvement (baseline / adaptive)", *c.labels],
            [
                [metric(key).label, *[factor(i[name]) for i in imp]]
                for name, key in IMPROVEMENT.items()
            ],
            numeric=set(range(1, len(c.runs) + 1)),
        )
    )
    return blocks


def compare_blocks(c: Comparison, out_dir: Path, generated: datetime) -> list[Block]:
    """The comparison page: runs, scenario differences, metrics side by side, overlays;
    ``generated`` the time it says it was generated (`formctl.report.read.index.generated_at`)."""
    blocks: list[Block] = [
        Heading(1, f"formctl report — comparison of {len(c.runs)} runs"),
        Para(f"Generated {generated:%Y-%m-%d %H:%M} by formctl {formctl.__version__}.", "muted"),
        Table(
            ["", "run", "date", "backend", "verdict (with Θ)", "baseline", "state"],
            [
                [
                    lab,
                    Link(e.name, rel(e.path, out_dir)),
                    e.created.strftime("%Y-%m-%d %H:%M:%S") if e.created else "—",
                    e.backend or "—",
                    variant_badge(e, e.main_variant or ""),
                    variant_badge(e, "baseline"),
                    state_text(e),
                ]
                for lab, e in zip(c.labels, c.runs, strict=True)
            ],
            anchor="verdicts",
        ),
        Heading(2, "Scenario fields that differ", "differences"),
    ]
    if c.differences:
        blocks.append(
            Table(
                ["field", *c.labels],
                [[Mono(k), *[exact(v) for v in vals]] for k, vals in c.differences],
                anchor="differences-table",
            )
        )
    else:
        blocks.append(Para("The resolved scenarios are identical.", "muted"))
    blocks += _metrics_tables(c)
    blocks += _overlays(c)
    return blocks


def _overlays(c: Comparison) -> list[Block]:
    from formctl.figures.compare import compare_deviations, compare_trajectories, png_bytes

    series: list[tuple[str, pd.DataFrame]] = []
    skipped: list[str] = []
    for lab, e in zip(c.labels, c.runs, strict=True):
        try:
            ts = pd.read_csv(e.path / "timeseries.csv", usecols=OVERLAY_COLUMNS)
            series.append((f"{lab}: {e.name}", ts))
        except (OSError, ValueError, pd.errors.ParserError) as exc:
            skipped.append(f"{lab} ({type(exc).__name__}: {str(exc).splitlines()[0]})")
    blocks: list[Block] = [Heading(2, "Overlaid trajectories and deviations", "overlays")]
    if skipped:
        blocks.append(
            Para(
                f"Left out of the plots, no readable timeseries.csv: {'; '.join(skipped)}.", "note"
            )
        )
    if not series:
        return blocks
    first = c.runs[0]
    path_xy = None
    try:
        from formctl.scenario import load_scenario
        from formctl.trajectory import dense_points

        path_xy = dense_points(load_scenario(first.path / "scenario.yaml").trajectory)[::20]
    except (FormctlError, OSError):
        pass
    spacing = float(first.params.get("spacing") or 0.2)
    crit = {**default_criteria(), **first.criteria}
    crit_f = float(crit["formation_error_pct"]) / 100 * spacing
    crit_p = float(crit["path_deviation_m"])
    settle = first.params.get("settle")
    blocks.append(
        Figure(
            "compare-trajectories.png",
            png_bytes(compare_trajectories(series, path_xy)),
            "Trajectories of every run (prescribed path of run A in grey)",
        )
    )
    blocks.append(
        Figure(
            "compare-deviations.png",
            png_bytes(compare_deviations(series, crit_f, crit_p, settle)),
            "Worst follower's formation error and worst robot's path deviation over "
            "time, criteria of run A dashed, settling time of run A shaded",
        )
    )
    return blocks
