"""Lines thinned to the saved resolution keep the picture: every extremum of each pixel column
(so each series' min and max) and the joins between columns, at most four points per pixel
column, a path within half a pixel of every sample; and a run's figures draw
no more than that from a long run."""

from __future__ import annotations

import numpy as np

from formctl.figures.decimate import along_path, envelope
from formctl.figures.run import run_figures
from formctl.results.store import PNG_DPI


def _noisy(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A heading-rate-like trace: a slow wave, white noise and a few one-sample spikes."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 60.0, n)
    y = np.sin(t / 3) + 0.2 * rng.standard_normal(n)
    y[rng.integers(0, n, 5)] += rng.choice([-3.0, 3.0], 5)
    return t, y


def test_envelope_keeps_every_column_extent_in_four_points_per_column():
    t, y = _noisy(6000)
    columns = 500
    keep = envelope(t, y, columns)
    assert np.all(np.diff(keep) > 0) and keep[0] == 0 and keep[-1] == len(t) - 1
    assert len(keep) <= 4 * columns < len(t)
    assert y[keep].max() == y.max() and y[keep].min() == y.min()
    bins = np.minimum((t / t[-1] * columns).astype(int), columns - 1)
    for b in range(columns):  # each column's vertical extent is the whole series' there
        here, kept = y[bins == b], y[keep][bins[keep] == b]
        assert kept.max() == here.max() and kept.min() == here.min()


def test_envelope_leaves_short_gapped_or_unordered_series_whole():
    t, y = _noisy(6000)
    assert len(envelope(t[:1900], y[:1900], 500)) == 1900  # fewer than 4 samples per column
    gap = y.copy()
    gap[100] = np.nan
    assert len(envelope(t, gap, 500)) == 6000  # a gap is drawn where it is
    assert len(envelope(t[::-1], y, 500)) == 6000


def test_envelope_joins_columns_as_the_whole_line_does():
    """From one pixel column to the next the thinned line joins the same two consecutive
    samples as the whole line: a one-sample spike is not drawn slanted into its neighbour."""
    t, y = _noisy(6000, seed=1)
    columns = 400
    keep = envelope(t, y, columns)
    bins = np.minimum((t / t[-1] * columns).astype(int), columns - 1)
    across = np.flatnonzero(bins[keep][1:] != bins[keep][:-1])
    assert len(across) == columns - 1
    assert np.all(keep[across + 1] - keep[across] == 1)


def test_along_path_stays_within_a_step_of_every_sample():
    """Each sample lies within a step of the drawn segment between the kept points around it
    (so of the drawn line)."""
    s = np.linspace(0, 4 * np.pi, 6000)
    x, y = np.cos(s) + 0.001 * np.sin(40 * s), np.sin(s)  # two turns of a 1 m circle, wobbling
    step = 0.005
    keep = along_path(x, y, step)
    assert keep[0] == 0 and keep[-1] == len(x) - 1 and len(keep) < len(x) / 2
    p = np.column_stack([x, y])
    seg = np.searchsorted(keep, np.arange(len(x)), side="right") - 1
    seg = np.minimum(seg, len(keep) - 2)  # the last sample ends the last segment
    a, b = p[keep[seg]], p[keep[seg + 1]]
    ab = b - a
    u = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0, 1)
    dist = np.hypot(*(a + u[:, None] * ab - p).T)
    assert dist.max() <= step


def test_run_figures_of_a_long_run_draw_at_most_four_points_per_pixel_column():
    n = 30_000  # 300 s at 100 Hz, per robot and variant
    t, e = _noisy(n, seed=2)
    cols: dict[str, np.ndarray] = {
        "t": np.tile(t, 4),
        "variant": np.repeat(np.array(["adaptive", "baseline"], dtype=object), 2 * n),
        "robot": np.tile(np.repeat([0, 1], n), 2),
    }
    s = np.tile(t, 4) / 10
    cols |= {"x": np.cos(s), "y": np.sin(s), "formation_error": np.abs(np.tile(e, 4)) / 100}
    for k in ("psi_rate", "omega", "m_omega", "F_psi", "theta_omega", "theta_v", "m_v"):
        cols[k] = np.tile(e, 4)
    path = np.column_stack([np.cos(np.linspace(0, 3, 300)), np.sin(np.linspace(0, 3, 300))])
    figs = run_figures(cols, path, 0.01, 5.0, "long")
    length = np.hypot(np.diff(cols["x"][:n]), np.diff(cols["y"][:n])).sum()  # a robot's path [m]
    for name, fig in figs.items():
        columns = round(fig.get_figwidth() * PNG_DPI)
        if name == "fig2_trajectories.png":  # a point per half pixel of path, at most
            bound = 2 * length / (np.ptp(fig.axes[0].get_xlim()) / columns) + 2
        else:
            bound = 4 * columns
        lines = [ln for ax in fig.axes for ln in ax.lines if len(ln.get_xdata()) > len(path)]
        assert lines, name
        for ln in lines:
            assert len(ln.get_xdata()) <= min(bound, n / 2), (name, ln.get_label())
    dev = figs["fig3a_deviations.png"].axes[0].lines[0].get_ydata()
    assert dev.max() == cols["formation_error"][:n].max()  # the adaptive leader's peak is drawn
