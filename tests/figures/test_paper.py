"""Figures for print (`formctl.figures.style`, ``--style paper``) and what every figure shares.

The printed size of a text is its font size × (printed width / figure width): a paper figure
is drawn at its printed width, so that its text is read at the size it is set in; the floor
is 7 pt (`MIN_PRINTED_PT`, the smallest size journals accept for figure text). Every Text
artist of the drawn figure is walked, tick labels, legend entries and titles included.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text
from PIL import Image
from typer.testing import CliRunner

from formctl.cli import app
from formctl.experiments.run import variants_of
from formctl.figures import palette, strip
from formctl.figures.compare import sweep_curve
from formctl.figures.run import run_figures
from formctl.figures.style import (
    DOUBLE,
    MIN_PRINTED_PT,
    PAPER_DPI,
    SINGLE,
    Style,
    parse_width,
    using,
)
from formctl.figures.sweep import heatmap, seed_bands, sweep_line, title_of
from formctl.loop.runner import simulate
from formctl.scenario import load_scenario
from formctl.trajectory import dense_points

SCENARIO = Path(__file__).resolve().parents[2] / "formctl" / "scenarios" / "column3.yaml"
FIG3A = "fig3a_deviations.png"


def cli(*args: str, ok: bool = True) -> Any:
    """formctl in-process; by default assert it succeeded."""
    result = CliRunner().invoke(app, list(args), catch_exceptions=False)
    if ok:
        assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="module")
def column3() -> tuple[pd.DataFrame, np.ndarray, float, float, str]:
    """column3 (its noise, disturbance and criteria), 30 s, with its baseline."""
    s = load_scenario(SCENARIO, ["time.duration=30"])
    names, scenarios = variants_of(s, True, None)
    ts = simulate(scenarios).timeseries(names)
    crit = s.criteria.formation_error_pct / 100 * s.formation.spacing
    return ts, dense_points(s.trajectory)[::20], crit, s.time.settle, s.name


def _texts(fig: Figure) -> list[Text]:
    """Every Text the figure shows, laid out as a draw lays it out (tick labels of ticks
    outside the view included: they carry their axis' size)."""
    FigureCanvasAgg(fig)
    fig.draw_without_rendering()
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def _printed(fig: Figure, width_in: float) -> list[tuple[float, str]]:
    """(printed size [pt], text) of every text of ``fig`` printed ``width_in`` wide."""
    scale = width_in / fig.get_figwidth()
    return [(t.get_fontsize() * scale, t.get_text()) for t in _texts(fig)]


def _sweep_frames() -> dict[str, pd.DataFrame]:
    """A 1-D μ sweep as `per_point` aggregates it: the adaptive variant diverges below
    μ = 0.004 s (NaN metrics), its error grows with μ; the baseline sits at 0.05 m."""
    mu = np.array([0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2])
    div = mu < 0.004

    def agg(y: np.ndarray, diverged: np.ndarray) -> pd.DataFrame:
        y = np.where(diverged, np.nan, y)
        return pd.DataFrame(
            {
                "controller.mu": mu,
                "path_deviation_max_m_mean": y,
                "formation_error_max_pct_mean": 1000 * y,
                "path_deviation_max_m_p5": 0.9 * y,
                "path_deviation_max_m_p95": 1.1 * y,
                "path_deviation_max_m_worst": 1.2 * y,
                "diverged": diverged,
            }
        )

    return {
        "adaptive": agg(1e-3 * (1 + 40 * mu), div),
        "baseline": agg(0.05 + 0 * mu, np.zeros_like(div)),
    }


def _paper_figures(column3, width: float) -> dict[str, Figure]:
    ts, path, crit, settle, name = column3
    curves = _sweep_frames()
    metrics = ["path_deviation_max_m", "formation_error_max_pct"]
    figs = run_figures(ts, path, crit, settle, name)
    figs["sweep.png"] = sweep_line(
        curves, "controller.mu", metrics, {"path_deviation_max_m": 0.01},
        {"low": 0.005, "high": 0.2}, {"low": 0.005, "high": 0.05}, 0.004, True,
        "column3: max path deviation against controller.mu, baseline and adaptive",
    )  # fmt: skip
    figs["seeds.png"] = seed_bands(curves, "controller.mu", metrics[0], 0.01, True, None, 5)
    return figs


@pytest.mark.parametrize("width", [SINGLE, DOUBLE])
def test_paper_figures_of_column3_print_every_text_at_7_pt_or_more(column3, width):
    with using(Style("paper", width)):
        figs = _paper_figures(column3, width)
        for name, fig in figs.items():
            assert fig.get_figwidth() == pytest.approx(width), name
            sizes = _printed(fig, width)
            assert len(sizes) > 20, name  # ticks, labels, legend, titles: all walked
            small = [(round(pt, 2), text) for pt, text in sizes if pt < MIN_PRINTED_PT]
            assert not small, f"{name}: {small}"
            # Nothing is cut at the page's edge: the drawn extent lies inside the figure.
            box = fig.get_tightbbox(fig.canvas.get_renderer())
            assert box.x0 >= -0.01 and box.y0 >= -0.01, name
            assert box.x1 <= width + 0.01 and box.y1 <= fig.get_figheight() + 0.01, name
            # Axis labels and titles do not overlap one another.
            r = fig.canvas.get_renderer()
            boxes = [
                (t.get_text(), t.get_window_extent(r))
                for ax in fig.axes
                for t in (ax.xaxis.label, ax.yaxis.label, ax.title)
                if t.get_text()
            ]
            for i, (a, ba) in enumerate(boxes):
                for b, bb in boxes[i + 1 :]:
                    assert not ba.overlaps(bb), f"{name}: {a!r} overlaps {b!r}"


def test_the_default_figures_print_below_7_pt_in_a_column_and_keep_their_own_size(column3):
    """What the paper style is for: a default figure (9 in wide) scaled into a 3.5 in column
    prints its tick labels at 10 × 3.5 / 9 ≈ 3.9 pt, and the default leaves rcParams alone."""
    ts, path, crit, settle, name = column3
    before = dict(matplotlib.rcParams)
    with using(Style()):
        fig = run_figures(ts, path, crit, settle, name, [FIG3A])[FIG3A]
    assert fig.get_figwidth() == 9.0
    assert min(pt for pt, _ in _printed(fig, SINGLE)) < 4.5
    assert dict(matplotlib.rcParams) == before
    with using(Style("paper")):
        assert matplotlib.rcParams["font.size"] == 8
    assert dict(matplotlib.rcParams) == before  # the paper style is scoped to its block


def test_panels_come_in_one_order_and_each_robot_in_one_colour_in_every_figure(column3):
    ts, path, crit, settle, name = column3
    figs = run_figures(ts, path, crit, settle, name)
    fig2, fig3a = figs["fig2_trajectories.png"], figs["fig3a_deviations.png"]
    titles2 = [ax.get_title() for ax in fig2.axes]
    titles3 = [ax.get_title() for ax in fig3a.axes]
    assert titles2 == titles3
    assert "baseline" in titles2[0] and "adaptive" in titles2[1]
    assert titles2[0].startswith("(a)") and titles2[1].startswith("(b)")

    def colours(fig: Figure) -> dict[str, str]:
        return {
            line.get_label(): matplotlib.colors.to_hex(line.get_color())
            for ax in fig.axes
            for line in ax.get_lines()
            if line.get_label() in ("leader", "robot 1", "robot 2")
        }

    expected = {"leader": palette.series(0), "robot 1": palette.series(1)}
    expected["robot 2"] = palette.series(2)
    assert colours(fig2) == colours(fig3a) == expected
    # Fig. 3b draws robot 1: its signals in robot 1's colour.
    fig3b = figs["fig3b_heading_theta.png"]
    tuned = [ln for ax in fig3b.axes for ln in ax.get_lines() if "tuned" in ln.get_label()]
    assert tuned and {matplotlib.colors.to_hex(ln.get_color()) for ln in tuned} == {
        palette.series(1)
    }
    # Sweep figures: the variants in the same order and in their own colours.
    curves = _sweep_frames()
    swept = sweep_line(
        {"adaptive": curves["adaptive"], "baseline": curves["baseline"]}, "controller.mu",
        ["path_deviation_max_m"], {}, None, None, None, True,
    )  # fmt: skip
    drawn = [ln for ln in swept.axes[0].get_lines() if ln.get_label() in palette.VARIANTS]
    assert [ln.get_label() for ln in drawn] == ["baseline", "adaptive"]
    for ln in drawn:
        assert matplotlib.colors.to_hex(ln.get_color()) == palette.variant(ln.get_label())


def test_fig3a_draws_the_leader_over_the_noisy_followers(column3):
    ts, path, crit, settle, name = column3
    fig = run_figures(ts, path, crit, settle, name, [FIG3A])[FIG3A]
    for ax in fig.axes:
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        leader, followers = lines["leader"], [lines["robot 1"], lines["robot 2"]]
        assert all(leader.get_zorder() > f.get_zorder() for f in followers)
        assert (leader.get_alpha() or 1.0) == 1.0
        assert all(0 < (f.get_alpha() or 1.0) < 1 for f in followers)


def test_every_title_names_the_scenario_the_quantity_and_the_variant(column3):
    ts, path, crit, settle, name = column3
    figs = run_figures(ts, path, crit, settle, name)
    quantity = {
        "fig2_trajectories.png": "robot paths",
        "fig3a_deviations.png": "deviation",
        "fig3b_heading_theta.png": "heading rate",
    }
    for file, fig in figs.items():
        title = fig.get_suptitle()
        assert title.startswith(f"{name}: ") and quantity[file] in title, (file, title)
    assert "adaptive" in figs["fig3b_heading_theta.png"].get_suptitle()
    # A sweep's: its metrics, what was swept, the variants drawn in the figures' order.
    title = title_of(name, ["path_deviation_max_m"], ["controller.mu"], ["adaptive", "baseline"])
    assert title == f"{name}: path deviation, max against controller.mu, baseline and adaptive"


def _marks(ax) -> tuple[np.ndarray, np.ndarray]:
    """(axes-fraction y of the × marks, axes-fraction y of every plotted value), as drawn."""
    FigureCanvasAgg(ax.figure)
    ax.figure.draw_without_rendering()
    to_axes = ax.transAxes.inverted()
    crosses, values = [], []
    for ln in ax.get_lines():
        xy = ln.get_transform().transform(np.column_stack(ln.get_data()).astype(float))
        y = to_axes.transform(xy)[:, 1]
        y = y[np.isfinite(y)]
        if ln.get_marker() == "x":
            crosses.append(y)
        elif ln.get_marker() in ("o", "s"):  # the variants' curves
            values.append(y)
    return np.concatenate(crosses), np.concatenate(values)


def test_diverged_points_sit_in_a_labelled_strip_above_every_value():
    curves = _sweep_frames()
    fig = sweep_line(curves, "controller.mu", ["path_deviation_max_m"], {}, None, None, None, True)
    ax = fig.axes[0]
    crosses, values = _marks(ax)
    assert len(crosses) == 2  # μ = 0.001, 0.002
    assert (crosses >= strip.STRIP[0]).all() and (crosses <= 1.0).all()
    assert values.max() <= strip.DATA_TOP + 1e-6  # the lowest value is not where × sit
    assert any(t.get_text() == "diverged" for t in ax.texts)
    # The report's curve from points.csv marks them the same way.
    rows = []
    for variant, agg in curves.items():
        for _, r in agg.iterrows():
            rows.append(
                {"point": 0, "seed": 1, "variant": variant, "controller.mu": r["controller.mu"],
                 "path_deviation_max_m": r["path_deviation_max_m_mean"],
                 "diverged": bool(r["diverged"])}
            )  # fmt: skip
    fig = sweep_curve(pd.DataFrame(rows), ["controller.mu"], "path_deviation_max_m", 0.01)
    crosses, _ = _marks(fig.axes[0])
    assert len(crosses) == 2 and (crosses >= strip.STRIP[0]).all()


def test_heatmap_in_the_paper_style_is_a_column_wide():
    mu, dt = [0.005, 0.01, 0.05], [0.01, 0.02]
    agg = pd.DataFrame(
        [
            {"point": i * 2 + j, "path_deviation_max_m_mean": 0.001 * (i + 1) * (j + 1),
             "diverged": i == 0 and j == 1, "pass": i > 0}
            for i in range(3) for j in range(2)
        ]
    )  # fmt: skip
    with using(Style("paper")):
        fig = heatmap(agg, "controller.mu", "time.dt", mu, dt, "path_deviation_max_m", True,
                      False, None, "column3: max path deviation over μ × dt, adaptive")  # fmt: skip
        sizes = _printed(fig, SINGLE)
    assert fig.get_figwidth() == SINGLE
    assert min(pt for pt, _ in sizes) >= MIN_PRINTED_PT


def test_widths_by_name_or_inches_and_one_line_for_any_other():
    assert parse_width("single") == SINGLE and parse_width("double") == DOUBLE
    assert parse_width("5") == 5.0 and parse_width("4.5in") == 4.5
    for bad in ("wide", "0.5", "100", ""):
        with pytest.raises(ValueError):
            parse_width(bad)


#: The runs of the tests below: the adaptive variant alone, 8 s, settled after 3 s.
SHORT_RUN = ["--set", "time.duration=8", "--set", "time.settle=3", "--no-baseline", "-q"]


def test_run_in_the_paper_style_writes_vector_pdf_a_column_wide(tmp_path):
    cli("run", str(SCENARIO), "--out", str(tmp_path), *SHORT_RUN, "--style", "paper")
    (folder,) = tmp_path.glob("*/*")
    again = tmp_path / "again"
    cli("run", str(SCENARIO), "--out", str(again), *SHORT_RUN, "--style", "paper")
    (twin,) = again.glob("*/*")
    for pdf in folder.glob("*.pdf"):  # same scenario and seed, same bytes
        assert (twin / pdf.name).read_bytes() == pdf.read_bytes(), pdf.name
    names = sorted(p.name for p in folder.glob("fig*"))
    assert names == ["fig2_trajectories.pdf", "fig3a_deviations.pdf", "fig3b_heading_theta.pdf"]
    pdf = (folder / "fig3a_deviations.pdf").read_bytes()
    box = re.search(rb"/MediaBox \[ ?0 0 ([\d.]+) ([\d.]+) ?\]", pdf)
    assert box is not None and float(box.group(1)) == pytest.approx(SINGLE * 72)
    assert b"/Type3" not in pdf  # TrueType fonts (pdf.fonttype 42), as journals ask
    bad = cli("run", str(SCENARIO), "--out", str(tmp_path / "x"), "--width", "wide", ok=False)
    assert bad.exit_code == 2 and "--width 'wide'" in bad.output


def test_a_default_run_still_writes_its_png_figures(tmp_path: Path):
    cli("run", str(SCENARIO), "--out", str(tmp_path), *SHORT_RUN)
    (folder,) = tmp_path.glob("*/*")
    assert sorted(p.suffix for p in folder.glob("fig*")) == [".png"] * 3


def test_the_report_draws_the_figures_it_regenerates_in_the_paper_style(tmp_path: Path):
    cli("run", str(SCENARIO), "--out", str(tmp_path), *SHORT_RUN, "--no-plots")
    out = tmp_path / "report"
    cli("report", str(tmp_path), "--out", str(out), "--format", "html", "--style", "paper")
    page = (out / "index.html").read_text(encoding="utf-8")
    # each drawn figure is a thumbnail linked to its full-size PNG beside the page
    linked = re.findall(r'<a href="(figures/[^"]+\.png)"><img class="thumb"[^>]* alt="Fig\. ', page)
    assert len(linked) == 3
    widths = {Image.open(out / href).size[0] for href in linked}
    assert widths == {round(SINGLE * PAPER_DPI)}
