"""A run's section of the report: verdicts, the table of its laws against the baseline (the rows
of `formctl.results.schema.TABLE`), parameters, eq. (2) bounds, the paper's figures, the resolved
scenario and links to the data."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from formctl.errors import FormctlError
from formctl.report.doc import Block, Code, Columns, Content, Heading, Para, Section, Table
from formctl.report.read.entries import RunEntry, ratio
from formctl.report.sections.drawn import kept_in, run_key
from formctl.report.sections.text import (
    badge,
    diag,
    factor,
    fmt,
    label_paras,
    links,
    provenance_block,
    variant_badge,
)
from formctl.report.sections.thumbs import figure
from formctl.results.schema import RUN_FIGURES, TABLE, default_criteria


def comparison_table(e: RunEntry) -> Table:
    """One row per `TABLE` metric: each variant's value, the criterion, and baseline / law for
    each law that compensates m (adaptive, integral: `formctl run --laws`) beside a baseline."""
    names: list[str] = [n for n in ("adaptive", "integral", "baseline") if n in e.variants]
    names += [n for n in e.variants if n not in names]
    laws = [n for n in ("adaptive", "integral") if n in e.variants] if "baseline" in names else []
    header = ["metric", *names, "criterion", *[f"baseline / {n}" for n in laws]]
    rows: list[list[Content]] = []
    for m in TABLE:
        crit = f"≤ {m.fmt(e.criteria.get(m.criterion))}" if m.criterion else ""
        row: list[Content] = [m.label, *[m.fmt(e.variants[n][m.key]) for n in names], crit]
        b = e.variants["baseline"] if laws else None
        for n in laws:
            a = e.variants[n]
            shown = b is not None and m.ratio and not (a["diverged"] or b["diverged"])
            r = ratio(b[m.key], a[m.key]) if shown and b is not None else None
            row.append(factor(r) if r is not None else "")
        rows.append(row)
    verdicts: list[Content] = ["verdict", *[variant_badge(e, n) for n in names], ""]
    rows.append(verdicts + [""] * len(laws))
    rows += [row + [""] * len(laws) for row in _seed_rows(e, names)]
    ratios = set(range(len(header) - len(laws), len(header)))
    return Table(header, rows, numeric=set(range(1, len(names) + 1)) | ratios)


def _heading(e: RunEntry) -> str:
    """The table's heading: Metrics for one variant (a recording, a single law), else the
    variants compared, "Adaptive vs baseline" for a default run (`formctl run --laws`: each)."""
    if len(e.variants) <= 1:
        return "Metrics"
    names: list[str] = [n for n in ("adaptive", "integral", "baseline") if n in e.variants]
    names += [n for n in e.variants if n not in names]
    return " vs ".join(names).capitalize()


def _seed_rows(e: RunEntry, names: list[str]) -> list[list[Content]]:
    """`formctl run --seeds`: per variant the passes over the seeds and the worst case of each
    criterion with its seed (``summary.json`` ``seeds``); none for a single-seed run."""
    spread = e.summary.seeds if e.summary is not None else None
    if spread is None or not spread.seeds:
        return []
    seeds = spread.seeds
    span = f"{seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    by = [spread.variants.get(n) for n in names]
    rows: list[list[Content]] = [
        [f"passed, seeds {span}", *[f"{v.passed} / {v.runs}" if v else "—" for v in by], ""]
    ]
    for m in TABLE:
        if not m.criterion:
            continue
        cells: list[Content] = []
        for v in by:
            w = v.worst.get(m.key) if v else None
            cells.append(f"{m.fmt(w.value)} (seed {w.seed})" if w else "—")
        crit = f"≤ {m.fmt(e.criteria.get(m.criterion))}"
        rows.append([f"worst {m.label}", *cells, crit])
    return rows


def _param_table(e: RunEntry) -> list[Block]:
    p = e.params
    if not p:
        return []
    A = p.get("A")
    rows: list[list[Content]] = [
        ["μ (fast contour)", fmt(p.get("mu"), " s")],
        [
            "A",
            diag([A[i][i] for i in range(3)])
            if isinstance(A, list)
            and len(A) == 3
            and all(isinstance(r, list) and len(r) == 3 for r in A)
            and all(A[i][j] == 0 for i in range(3) for j in range(3) if i != j)
            else fmt(A),
        ],
        [
            "dt / duration / settle",
            f"{fmt(p.get('dt'))} s / {fmt(p.get('duration'))} s / {fmt(p.get('settle'))} s",
        ],
        [
            "formation",
            f"{p.get('robots', '?')} robots, {p.get('formation', '?')}, spacing "
            f"{fmt(p.get('spacing'), ' m')}",
        ],
        ["trajectory", f"{p.get('trajectory', '?')} at {fmt(p.get('speed'), ' m/s')}"],
        ["differentiator", f"{p.get('differentiator', '?')}, τ = {fmt(p.get('tau'), ' s')}"],
        ["disturbance scale", fmt(p.get("disturbance_scale"))],
        [
            "pose noise (xy / ψ)",
            f"{fmt(p.get('noise_xy'), ' m')} / {fmt(p.get('noise_psi'), ' rad')}",
        ],
        ["seed", fmt(p.get("seed"))],
    ]
    if "integral" in e.variants:
        rows.insert(1, ["k_i (integral action)", fmt(p.get("ki"), " s⁻²")])
    blocks: list[Block] = [Heading(4, "Parameters"), Table(["parameter", "value"], rows)]
    if e.bounds and len(e.bounds) <= 12:
        brow: list[list[Content]] = [
            [
                str(i),
                fmt(b.get("m_v_max"), " m/s"),
                fmt(b.get("m_omega_max"), " rad/s"),
                fmt(b.get("dm_v_max"), " m/s²"),
                fmt(b.get("dm_omega_max"), " rad/s²"),
            ]
            for i, b in enumerate(e.bounds)
        ]
        blocks += [
            Heading(4, "Disturbance bounds, eq. (2)"),
            Table(
                ["robot", "|m_v| max", "|m_ω| max", "|ṁ_v| max", "|ṁ_ω| max"],
                brow,
                numeric={1, 2, 3, 4},
            ),
        ]
    return blocks


#: What each figure shows, whatever the variants (`caption` adds their panels).
_SHOWN = {
    "fig2_trajectories.png": "Fig. 2 — trajectories of the robots over the prescribed path",
    "fig3a_deviations.png": "Fig. 3a — deviation of each robot from its prescribed position",
}
#: How a caption names a variant's panel.
_PANEL = {"baseline": "without Θ", "integral": "with integral action", "adaptive": "with Θ"}


def caption(name: str, e: RunEntry) -> str:
    """The caption of the run figure ``name`` for the variants ``e`` holds: the paper's
    "without (a) and with (b) the tuned Θ" for a run with its baseline, the panels in the
    figure's order (`formctl.figures.palette.VARIANT_ORDER`) for others, and the one variant
    for a run of one."""
    from formctl.figures.palette import in_order  # colours and order only: no matplotlib

    if name not in _SHOWN:
        fixed = dict(RUN_FIGURES).get(name, name)
        if name == "fig3b_heading_theta.png" and "adaptive" not in e.variants:
            return "Fig. 3b — heading rate F_ψ vs ψ̇ (no adaptive variant: no Θ to show)"
        return fixed
    variants = in_order(e.variants)
    if variants == ["baseline", "adaptive"]:
        return f"{_SHOWN[name]}, without (a) and with (b) the tuned Θ"
    if len(variants) == 1:
        return f"{_SHOWN[name]}, {_PANEL.get(variants[0], variants[0])} ({variants[0]})"
    panels = ", ".join(
        f"({'abcdefgh'[i] if i < 8 else i}) {_PANEL.get(v, v)} ({v})"
        for i, v in enumerate(variants)
    )
    return f"{_SHOWN[name]}: {panels}"


def _regenerate_run_figures(e: RunEntry, missing: list[str]) -> dict[str, bytes]:
    """Figures of a run drawn again from its timeseries.csv (for runs made with --no-plots)."""
    from formctl.figures.compare import png_bytes
    from formctl.figures.run import run_figures

    ts = pd.read_csv(e.path / "timeseries.csv")
    path_xy = None
    try:
        from formctl.scenario import load_scenario
        from formctl.trajectory import dense_points

        s = load_scenario(e.path / "scenario.yaml")
        path_xy = dense_points(s.trajectory)[::20]
    except (FormctlError, OSError):
        pass
    if path_xy is None:
        lead = ts[(ts["robot"] == 0) & (ts["variant"] == ts["variant"].iloc[0])]
        path_xy = lead[["x_ref", "y_ref"]].to_numpy()
    spacing = float(e.params.get("spacing") or 0.2)
    crit = float({**default_criteria(), **e.criteria}["formation_error_pct"]) / 100 * spacing
    settle = float(e.params.get("settle") or 0.0)
    figures = run_figures(ts, path_xy, crit, settle, e.scenario, missing)
    return {name: png_bytes(fig) for name, fig in figures.items()}


def _drawn_figures(
    e: RunEntry, missing: list[str], out_dir: Path
) -> tuple[dict[str, bytes], dict[str, str]]:
    """The ``missing`` figures of ``e`` (in that order): kept in the report's folder from an
    earlier report where drawn from the same inputs, else drawn; and each one's key
    (`formctl.report.sections.drawn`)."""
    store = kept_in(out_dir)
    keys = {name: run_key(e, name) for name in missing}
    found = {n: store.drawn(f"{e.anchor}-{n}", keys[n]) for n in missing}
    todo = [n for n in missing if found[n] is None]
    fresh = _regenerate_run_figures(e, todo) if todo else {}
    made = {n: png for n in missing if (png := found[n] or fresh.get(n)) is not None}
    return made, keys


def _run_figures(e: RunEntry, regenerate: bool, linked: bool, out_dir: Path) -> list[Block]:
    blocks: list[Block] = []
    have = {name: p.read_bytes() for name, p in e.figures.items()}
    missing = [name for name, _ in RUN_FIGURES if name not in have]
    made: dict[str, bytes] = {}
    keys: dict[str, str] = {}
    why = ""
    if missing and e.state != "incomplete":
        if not regenerate:
            why = "not regenerated (--no-regenerate)"
        elif "timeseries.csv" not in e.files:
            why = "no timeseries.csv to draw them from"
        else:
            try:
                made, keys = _drawn_figures(e, missing, out_dir)
            except (OSError, ValueError, KeyError, pd.errors.ParserError) as exc:
                why = f"could not be drawn from timeseries.csv: {type(exc).__name__}: {exc}"
    if missing and e.state == "incomplete":
        why = "the run did not finish"
    if made:
        blocks.append(
            Para(
                f"{', '.join(made)} drawn from timeseries.csv by the report "
                "(the run wrote no figures).",
                "muted",
            )
        )
    for name, _ in RUN_FIGURES:
        png = have.get(name) or made.get(name)
        if png:  # a file in the run folder (a thumbnail linked to it), or drawn here
            file = e.figures[name] if name in have else None
            key = "" if name in have else keys[name]
            blocks.append(figure(f"{e.anchor}-{name}", png, caption(name, e), file, linked, key))
    gone = [n for n in missing if n not in made]
    if gone:
        blocks.append(Para(f"Figures missing ({', '.join(gone)}): {why}.", "note"))
    return blocks


def run_section(
    e: RunEntry, out_dir: Path, regenerate: bool = True, linked: bool = True
) -> Section:
    """One run: verdicts, comparison table, parameters, figures, resolved scenario, data
    (``linked``: thumbnails and large files linked to the run folder, else all embedded or
    named: `formctl.report.sections.thumbs`)."""
    s = e.summary
    facts: list[Content] = [badge(e.overall), "  "]
    when = e.created.strftime("%Y-%m-%d %H:%M:%S") if e.created else "date unknown"
    facts.append(f"{when} · backend {e.backend or '?'}")
    if s is not None and s.poses is not None:
        facts.append(f" · measured on {s.poses} poses" + (f" (truth {s.truth})" if s.truth else ""))
    if s is not None and s.ticks is not None:
        facts.append(f" · {s.ticks} of {s.ticks_planned} ticks")
    blocks: list[Block] = [Heading(3, f"Run {e.name}", None), Para(facts)]
    if s is not None:
        blocks += label_paras(s.name, s.tags, None)
    description = (s.description if s else None) or e.scenario_data.get("description")
    if description:
        blocks.append(Para(str(description)))
    if s is not None:
        blocks += label_paras(None, None, s.note)
    if e.reason:
        blocks.append(Para(f"{e.state.capitalize()}: {e.reason}.", "note"))
    if e.unverified:
        blocks.append(Para(f"UNVERIFIED: {e.unverified}.", "note"))
    for n in e.notes:
        blocks.append(Para(n, "muted"))
    groups: list[list[Block]] = []
    if e.variants:
        settle = e.params.get("settle")
        groups.append(
            [
                Heading(
                    4,
                    _heading(e) + (f" — steady regime t ≥ {fmt(settle)} s" if settle else ""),
                ),
                comparison_table(e),
            ]
        )
    params = _param_table(e)
    if params:
        groups.append(params)
    if groups:
        blocks.append(Columns(groups))
    for n, v in e.variants.items():
        if v["diverged"]:
            at = fmt(v["diverged_at_s"], " s")
            blocks.append(
                Para(
                    f"{n} diverged at {at}: its metrics cover only the ticks before that.", "muted"
                )
            )
    blocks += _run_figures(e, regenerate, linked, out_dir)
    if e.scenario_text:
        blocks.append(Code(e.scenario_text, "Resolved scenario (scenario.yaml)"))
    made_by = provenance_block(s.provenance if s is not None else None)
    if made_by is not None:
        blocks.append(made_by)
    if e.files:
        blocks.append(links(e.path, e.files, out_dir, linked))
    return Section(e.anchor, blocks)
