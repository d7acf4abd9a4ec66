"""The figures are fit for a paper: a quantity on every axis (mathtext symbols), legends off the
data, the path drawn over the robots' extent only, decade ticks on log axes, no legend entry
without a line on a robot run (m unknown), PNG at ≥ 150 dpi, and PDF / SVG with the same bytes
for the same input. Rendered for a simulated run and for the same run as robots record it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

import formctl
from formctl.figures import palette
from formctl.figures.run import run_figures
from formctl.figures.sweep import sweep_line
from formctl.loop.runner import simulate
from formctl.results.store import PNG_DPI, ResultFolder
from formctl.scenario import load_scenario
from formctl.trajectory import dense_points

FIG3A, FIG3B = "fig3a_deviations.png", "fig3b_heading_theta.png"


@pytest.fixture(scope="module")
def sim() -> tuple[pd.DataFrame, np.ndarray]:
    s = load_scenario(None, ["time.duration=6", "time.settle=2"])
    ts = simulate(
        [
            s,
            s.model_copy(
                update={"controller": s.controller.model_copy(update={"adaptive": False})}
            ),
        ]
    ).timeseries(["adaptive", "baseline"])
    return ts, dense_points(s.trajectory)[::20]


def robot_run(ts: pd.DataFrame) -> pd.DataFrame:
    """The run as a robot run records it: m is unknown."""
    return ts.assign(m_v=np.nan, m_omega=np.nan)


def recording(ts: pd.DataFrame) -> pd.DataFrame:
    """The run as `formctl evaluate` judges a recording of it: poses only."""
    unknown = ("v", "omega", "theta_v", "theta_omega", "m_v", "m_omega", "F_psi", "psi_rate")
    return ts.assign(**dict.fromkeys(unknown, np.nan))


def _fig3b(ts: pd.DataFrame, path: np.ndarray):
    return run_figures(ts, path, 0.01, 2.0, "column3", [FIG3B])[FIG3B]


def test_fig3b_leaves_out_what_a_recording_does_not_hold_and_says_so(sim):
    ts, path = sim
    note = _fig3b(recording(ts), path)
    FigureCanvasAgg(note).draw()
    assert note.axes == []  # no empty panels
    assert any("recording holds poses only" in t.get_text() for t in note.texts)
    # Θ absent, the heading rates recorded: the heading panel alone, and the figure says why.
    fig = _fig3b(ts.assign(theta_v=np.nan, theta_omega=np.nan), path)
    _check(fig)
    assert len(fig.axes) == 1 and "heading rate" in fig.axes[0].get_ylabel()
    assert "Theta" in fig.get_supxlabel() and "heading rate" not in fig.get_supxlabel()
    full = _fig3b(ts, path)
    assert len(full.axes) == 3 and full.get_supxlabel() == ""


def _check(fig) -> None:
    FigureCanvasAgg(fig)
    fig.draw_without_rendering()  # laid out as a draw lays it out, no pixels
    for ax in fig.axes:
        label = ax.get_ylabel()
        assert label and not label.startswith("["), f"no quantity on the y axis: {label!r}"
        legend = ax.get_legend()
        if legend is not None:  # off the data: the legend box does not overlap the axes
            lb, ab = legend.get_window_extent(), ax.get_window_extent()
            assert lb.x0 >= ab.x1 - 1, "legend on the data"
            for text, handle in zip(legend.get_texts(), legend.legend_handles, strict=True):
                assert handle is not None, text.get_text()
    assert any(ax.get_xlabel() for ax in fig.axes)


@pytest.mark.parametrize("kind", ["sim", "robot"])
def test_run_figures(sim, kind):
    ts, path = sim
    ts = ts if kind == "sim" else robot_run(ts)
    figs = run_figures(ts, path, 0.01, 2.0, "column3")
    for fig in figs.values():
        _check(fig)
    labels = [
        t.get_text()
        for ax in figs["fig3b_heading_theta.png"].axes
        if ax.get_legend()
        for t in ax.get_legend().get_texts()
    ]
    assert any("$m_" in t for t in labels) == (kind == "sim")  # no entry for an absent line
    assert "$e$" in figs["fig3a_deviations.png"].axes[0].get_ylabel()
    ax = figs["fig2_trajectories.png"].axes[0]
    drawn = ax.lines[0].get_xdata()  # the prescribed path
    assert drawn.max() <= ts["x"].max() + 0.1 * np.ptp(ts["x"]) + 0.05
    assert drawn.max() < path[:, 0].max()  # the 6 s run ends long before the path does


def test_figures_are_deterministic_and_png_at_150_dpi(sim, tmp_path):
    """Fig. 3a of the adaptive variant, written twice in each format."""
    ts, path = sim
    adaptive = ts[ts["variant"] == "adaptive"]

    def fig():  # a new figure per file, as a run draws it
        return run_figures(adaptive, path, 0.01, 2.0, "x", [FIG3A])[FIG3A]

    folder = ResultFolder(tmp_path)
    for fmt in ("png", "pdf", "svg"):
        a = folder.write_figure(f"a.{fmt}", fig()).read_bytes()
        b = folder.write_figure(f"b.{fmt}", fig()).read_bytes()
        assert a == b and len(a) > 1000, fmt
    from PIL import Image

    assert PNG_DPI >= 150
    with Image.open(tmp_path / "a.png") as im:
        f = fig()
        assert im.size == (round(f.get_figwidth() * PNG_DPI), round(f.get_figheight() * PNG_DPI))


def test_sweep_log_axes_have_decade_ticks():
    mu = np.array([0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2])
    y = 1e-3 * (1 + 40 * mu)  # 1 … 9 mm: less than one decade
    curve = pd.DataFrame({"controller.mu": mu, "path_deviation_max_m_mean": y, "diverged": False})
    fig = sweep_line(
        {"adaptive": curve},
        "controller.mu",
        ["path_deviation_max_m"],
        {"path_deviation_m": 0.01},
        None,
        None,
        None,
        log_x=True,
    )
    _check(fig)
    ax = fig.axes[0]
    lo, hi = ax.get_xlim()
    decades_x = [t for t in ax.get_xticks() if lo <= t <= hi]
    assert len(decades_x) >= 2  # 10^-2 and 10^-1 at least
    assert np.allclose(np.log10(decades_x), np.round(np.log10(decades_x)))
    labelled_y = [
        t.get_text() for t in ax.get_yticklabels(minor=True) + ax.get_yticklabels() if t.get_text()
    ]
    assert len(labelled_y) >= 2  # a span under one decade still reads


def test_every_figure_and_scene_colour_comes_from_the_palette():
    """One owner for the colours (`formctl.figures.palette`): robot k is one colour in the
    figures, the animation, a comparison and the MCAP scene. A hex literal elsewhere in those
    modules would be a second owner."""
    root = Path(formctl.__file__).parent
    modules = [*(root / "figures").glob("*.py"), root / "results" / "export" / "scene.py"]
    hex_colour = re.compile(r"#[0-9a-fA-F]{6}\b")
    for module in modules:
        if module.name != "palette.py":
            assert not hex_colour.findall(module.read_text()), module.name
    assert palette.series(0) == palette.series(len(palette.SERIES)) == palette.SERIES[0]
    assert len(set(palette.SERIES)) == len(palette.SERIES)
