"""Figures of a run, after the paper's: DataFrame → matplotlib Figure, never shown.

* `trajectories` — Fig. 2: the group's paths without (a) and with (b) the tuned parameter Θ;
* `deviations` — Fig. 3a: each robot's deviation from its prescribed position over time;
* `heading_and_theta` — Fig. 3b: desired vs actual heading rate, and Θ against the true m; the
  panels of signals a table does not hold (a recording judged by ``formctl evaluate`` has poses
  only) are left out and the figure says why.

Figures are built with `matplotlib.figure.Figure` (no pyplot, no global state, no display).
Input is the ``timeseries.csv`` table (`formctl.loop.recorder.COLUMNS`): a mapping of columns
(`formctl.results.table.Columns`, as `formctl run` holds it, no pandas) or a pandas DataFrame
(read back by the report). Lines are thinned to the saved resolution (`formctl.figures.decimate`:
every extremum of each pixel column kept), so that a long run costs pixels, not samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from formctl.figures import palette
from formctl.figures.decimate import along_path, envelope
from formctl.results.schema import RUN_FIGURES
from formctl.results.store import PNG_DPI

_VARIANT_TITLES = {
    "baseline": r"without $\Theta$ (baseline)",
    "adaptive": r"with $\Theta$ (adaptive)",
    "integral": r"integral action (integral)",
}
#: Legends sit outside the axes, to the right, never on the data.
_OUTSIDE: dict[str, Any] = {
    "loc": "upper left",
    "bbox_to_anchor": (1.01, 1.0),
    "borderaxespad": 0.0,
}


def within(path_xy: np.ndarray, x: np.ndarray, y: np.ndarray, pad: float) -> np.ndarray:
    """The points of path_xy (P, 2) inside the robots' extent (x, y) grown by ``pad`` [m]: the
    path is drawn where the robots went, not to its end when a run stops early."""
    inside = (
        (path_xy[:, 0] >= x.min() - pad)
        & (path_xy[:, 0] <= x.max() + pad)
        & (path_xy[:, 1] >= y.min() - pad)
        & (path_xy[:, 1] <= y.max() + pad)
    )
    return path_xy[inside] if inside.any() else path_xy[:0]


class _Series:
    """The time series table by variant and robot: numpy columns, rows picked by mask."""

    def __init__(self, ts: Any):
        self.cols = {str(k): np.asarray(ts[k]) for k in ts}
        self.variant = self.cols["variant"].astype(str)
        self.robot = self.cols["robot"]
        self.variants = set(self.variant.tolist())
        self.robots = sorted(set(self.robot.tolist()))

    def ordered(self, first: Sequence[str]) -> list[str]:
        """The variants present, in the order ``first`` gives (else sorted)."""
        return [v for v in first if v in self.variants] or sorted(self.variants)

    def rows(self, variant: str | None, robot: int) -> dict[str, np.ndarray]:
        """The columns of one robot of one variant (``variant`` None: of any variant)."""
        mask = self.robot == robot
        if variant is not None:
            mask &= self.variant == variant
        return {k: v[mask] for k, v in self.cols.items()}


def _line(ax: Any, t: np.ndarray, y: np.ndarray, **style: Any) -> None:
    """y(t) drawn at the figure's pixel columns (`envelope`)."""
    keep = envelope(t, y, round(ax.figure.get_figwidth() * PNG_DPI))
    ax.plot(t[keep], y[keep], **style)


def _colors(n: int) -> list[str]:
    return [palette.series(i) for i in range(n)]


def trajectories(ts: Any, path_xy: np.ndarray, title: str = "") -> Figure:
    """Fig. 2: robot paths per variant over the prescribed path (path_xy: (M, 2) [m]).

    One panel per variant, stacked, in true proportions (equal axes), sized to the path and the
    robots' tracks so that a long flat path does not leave a page of white.
    """
    series = _Series(ts)
    variants = series.ordered(("baseline", "integral", "adaptive"))
    rx, ry = series.cols["x"].astype(float), series.cols["y"].astype(float)
    rx, ry = rx[np.isfinite(rx)], ry[np.isfinite(ry)]
    if len(rx):
        path_xy = within(path_xy, rx, ry, 0.05 * max(np.ptp(rx), np.ptp(ry), 0.2))
    xs = np.concatenate([path_xy[:, 0], rx])
    ys = np.concatenate([path_xy[:, 1], ry])
    pad = 0.05 * max(np.ptp(xs), np.ptp(ys), 0.2)
    xlim = (xs.min() - pad, xs.max() + pad)
    ylim = (ys.min() - pad, ys.max() + pad)
    width = 9.0
    panel = float(np.clip(width * 0.7 * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]), 1.6, 6.0))
    height = len(variants) * (panel + 0.7) + 0.5
    fig = Figure(figsize=(width, height), layout="constrained")
    # Half a pixel [m]: a pixel of the equal-aspect panels is at least this wide.
    step = 0.5 * max(np.ptp(xlim) / width, np.ptp(ylim) / height) / PNG_DPI
    axes = fig.subplots(len(variants), 1, squeeze=False)[:, 0]
    robots = series.robots
    colors = _colors(len(robots))
    for ax, (label, variant) in zip(axes, enumerate(variants), strict=True):
        ax.plot(path_xy[:, 0], path_xy[:, 1], color="0.6", lw=3, alpha=0.5, label="prescribed path")
        for r, c in zip(robots, colors, strict=True):
            dr = series.rows(variant, r)
            x, y = dr["x"].astype(float), dr["y"].astype(float)
            keep = along_path(x, y, step)
            ax.plot(x[keep], y[keep], color=c, lw=1.0, label="leader" if r == 0 else f"robot {r}")
            if len(x):
                ax.plot(x[-1], y[-1], "o", color=c, ms=4)
        letter = "ab"[label] if label < 2 else str(label)
        ax.set_title(f"({letter}) {_VARIANT_TITLES.get(variant, variant)}", fontsize=10)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_ylabel("$y$ [m]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("$x$ [m]")
    axes[0].legend(fontsize=8, **_OUTSIDE)
    if title:
        fig.suptitle(title)
    return fig


def deviations(ts: Any, criterion_m: float, settle: float, title: str = "") -> Figure:
    """Fig. 3a: deviation e of every robot from its prescribed position [m] over time [s]."""
    series = _Series(ts)
    variants = series.ordered(("adaptive", "integral", "baseline"))
    fig = Figure(figsize=(9.0, 2.6 * len(variants) + 0.6), layout="constrained")
    axes = fig.subplots(len(variants), 1, squeeze=False, sharex=True)[:, 0]
    robots = series.robots
    for ax, variant in zip(axes, variants, strict=True):
        for r, c in zip(robots, _colors(len(robots)), strict=True):
            dr = series.rows(variant, r)
            _line(
                ax,
                dr["t"].astype(float),
                dr["formation_error"].astype(float),
                color=c,
                lw=0.9,
                label="leader" if r == 0 else f"robot {r}",
            )
        ax.axhline(criterion_m, color="k", ls="--", lw=0.8, label=f"criterion {criterion_m:g} m")
        ax.axvspan(0, settle, color="0.85", alpha=0.5, lw=0, label="settling (excluded)")
        ax.set_ylabel("deviation $e$ [m]")
        ax.set_title(_VARIANT_TITLES.get(variant, variant), fontsize=10)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("$t$ [s]")
    axes[0].legend(fontsize=8, **_OUTSIDE)
    if title:
        fig.suptitle(title)
    return fig


#: The columns of Fig. 3b.
_FIG3B = ("t", "psi_rate", "omega", "m_omega", "F_psi", "theta_omega", "theta_v", "m_v")


def heading_and_theta(ts: Any, robot: int = 0, title: str = "") -> Figure:
    """Fig. 3b: desired F_ψ vs measured ψ̇, and Θ vs the true disturbance m, for one robot.

    A panel whose signals the table does not hold (all NaN: a recording judged by ``formctl
    evaluate`` has poses only, a baseline has no Θ) is left out, and the figure says which and
    why; with none left it is a single note."""
    series = _Series(ts)
    d = series.rows("adaptive", robot)
    if not len(d["t"]):
        d = series.rows(None, robot)
    d = {k: d[k].astype(float) for k in _FIG3B}
    t = d["t"]

    def held(*cols: str) -> bool:
        return any(bool(np.isfinite(d[c]).any()) for c in cols)

    rate, theta = held("F_psi", "psi_rate"), held("theta_omega", "theta_v")
    left_out = [
        text
        for shown, text in (
            (rate, r"heading rate ($F_\psi$, $\dot\psi$)"),
            (theta, r"tuned $\Theta$ against $m$"),
        )
        if not shown
    ]
    panels = int(rate) + 2 * int(theta)
    name = "leader" if robot == 0 else f"robot {robot}"
    suptitle = title or rf"{name}: heading rate and the tuned parameter $\Theta$"
    why = (
        "not recorded: "
        + " and ".join(left_out)
        + " (a recording holds poses only; Θ exists only with adaptation)"
    )
    if panels == 0:
        fig = Figure(figsize=(9.0, 1.5), layout="constrained")
        fig.text(0.5, 0.45, f"Fig. 3b: {why}.", ha="center", va="center", wrap=True)
        fig.suptitle(suptitle)
        return fig
    fig = Figure(figsize=(9.0, 1.0 + 2.0 * panels), layout="constrained")
    axes = list(fig.subplots(panels, 1, sharex=True, squeeze=False)[:, 0])
    known = bool(np.isfinite(d["m_omega"]).any())  # m is known in simulation only
    if rate:
        ax1 = axes.pop(0)
        _line(ax1, t, d["psi_rate"], color="0.75", lw=0.5, label=r"measured $\dot\psi$ (filtered)")
        if known:  # the true rate ψ̇ = ω − m_ω of model (1)
            _line(ax1, t, d["omega"] - d["m_omega"], color="k", lw=0.9,
                  label=r"actual $\dot\psi = \omega - m_\omega$")  # fmt: skip
        _line(ax1, t, d["F_psi"], color=palette.series(1), lw=1.0, ls="--",
              label=r"desired $F_\psi$")  # fmt: skip
        ax1.set_ylabel(r"heading rate $\dot\psi$, $F_\psi$ [rad/s]")
    if theta:
        ax2, ax3 = axes
        _line(ax2, t, d["theta_omega"], color=palette.series(0), lw=0.8,
              label=r"tuned $\Theta_\omega$")  # fmt: skip
        _line(ax3, t, d["theta_v"], color=palette.series(2), lw=0.8, label=r"tuned $\Theta_v$")
        if known:
            _line(ax2, t, d["m_omega"], color="k", lw=1.2, ls="--", label=r"true $m_\omega$",
                  zorder=3)  # fmt: skip
            _line(ax3, t, d["m_v"], color="k", lw=1.2, ls="--", label="true $m_v$", zorder=3)
            ax2.set_ylabel(r"$\Theta_\omega$, $m_\omega$ [rad/s]")
            ax3.set_ylabel(r"$\Theta_v$, $m_v$ [m/s]")
        else:
            ax2.set_ylabel(r"$\Theta_\omega$ [rad/s]")
            ax3.set_ylabel(r"$\Theta_v$ [m/s]")
    drawn = fig.axes
    drawn[-1].set_xlabel("$t$ [s]")
    for ax in drawn:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, **_OUTSIDE)
    if left_out:
        fig.supxlabel(f"Panels left out, {why}.", fontsize=8)
    fig.suptitle(suptitle)
    return fig


def run_figures(
    ts: Any,
    path_xy: np.ndarray,
    criterion_m: float,
    settle: float,
    title: str,
    names: Sequence[str] | None = None,
) -> dict[str, Figure]:
    """The figures of one run (all of `RUN_FIGURES`, or those in ``names``), by file name.

    ts: the ``timeseries.csv`` table (columns or a DataFrame); path_xy (P, 2) [m] points along
    the path; criterion_m the formation criterion [m]; settle [s] the start of the steady
    regime. Fig. 3b shows robot 1 (the first follower), or the leader when it is alone.
    """
    robot = 1 if len(set(np.asarray(ts["robot"]).tolist())) > 1 else 0
    makers = {
        "fig2_trajectories.png": lambda: trajectories(ts, path_xy, title),
        "fig3a_deviations.png": lambda: deviations(ts, criterion_m, settle, title),
        "fig3b_heading_theta.png": lambda: heading_and_theta(ts, robot),
    }
    wanted = [n for n, _ in RUN_FIGURES] if names is None else list(names)
    return {name: makers[name]() for name in wanted}
