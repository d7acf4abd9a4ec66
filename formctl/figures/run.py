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

Sizes, fonts and legends follow the style in force (`formctl.figures.style`); panels come in
`formctl.figures.palette.VARIANT_ORDER` and each robot keeps its colour (`palette.series`) in
every figure. Every title names the scenario and what is shown.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from formctl.figures import palette
from formctl.figures.decimate import along_path, envelope
from formctl.figures.style import current, legend, title
from formctl.results.schema import RUN_FIGURES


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

    def ordered(self) -> list[str]:
        """The variants present, in `formctl.figures.palette.VARIANT_ORDER`."""
        return palette.in_order(sorted(self.variants))

    def rows(self, variant: str | None, robot: int) -> dict[str, np.ndarray]:
        """The columns of one robot of one variant (``variant`` None: of any variant)."""
        mask = self.robot == robot
        if variant is not None:
            mask &= self.variant == variant
        return {k: v[mask] for k, v in self.cols.items()}


def _line(ax: Any, t: np.ndarray, y: np.ndarray, **style: Any) -> None:
    """y(t) drawn at the figure's pixel columns (`envelope`)."""
    keep = envelope(t, y, round(ax.figure.get_figwidth() * current().dpi))
    ax.plot(t[keep], y[keep], **style)


def _robot(r: int) -> str:
    """A robot's name in a legend."""
    return "leader" if r == 0 else f"robot {r}"


def _panel_title(index: int, variant: str) -> str:
    """``(a) without Θ (baseline)``: the same letter and words for a variant in Fig. 2 and 3a."""
    letter = "abcdefgh"[index] if index < 8 else str(index)
    return f"({letter}) {palette.VARIANT_TITLES.get(variant, variant)}"


def _suptitle(fig: Figure, scenario: str, shown: str) -> None:
    """The figure's title: the scenario's name and what the figure shows."""
    title(fig, f"{scenario}: {shown}" if scenario else shown[:1].upper() + shown[1:])


def trajectories(ts: Any, path_xy: np.ndarray, scenario: str = "") -> Figure:
    """Fig. 2: robot paths per variant over the prescribed path (path_xy: (M, 2) [m]).

    One panel per variant, stacked in `formctl.figures.palette.VARIANT_ORDER`, in true
    proportions (equal axes), sized to the path and the robots' tracks so that a long flat path
    does not leave a page of white; ``scenario`` names the run in the title.
    """
    style = current()
    series = _Series(ts)
    variants = series.ordered()
    rx, ry = series.cols["x"].astype(float), series.cols["y"].astype(float)
    rx, ry = rx[np.isfinite(rx)], ry[np.isfinite(ry)]
    if len(rx):
        path_xy = within(path_xy, rx, ry, 0.05 * max(np.ptp(rx), np.ptp(ry), 0.2))
    xs = np.concatenate([path_xy[:, 0], rx])
    ys = np.concatenate([path_xy[:, 1], ry])
    pad = 0.05 * max(np.ptp(xs), np.ptp(ys), 0.2)
    xlim = (xs.min() - pad, xs.max() + pad)
    ylim = (ys.min() - pad, ys.max() + pad)
    width = style.figure_width(9.0)
    # The panels' room: beside the legend (default), or the full width (paper: legend below).
    room, low, gap = (width - 0.6, 0.6, 0.5) if style.paper else (width * 0.7, 1.6, 0.7)
    panel = float(np.clip(room * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]), low, 6.0))
    height = len(variants) * (panel + gap) + (1.0 if style.paper else 0.5)
    fig = Figure(figsize=(width, height), layout="constrained")
    # Half a pixel [m]: a pixel of the equal-aspect panels is at least this wide.
    step = 0.5 * max(np.ptp(xlim) / width, np.ptp(ylim) / height) / style.dpi
    axes = fig.subplots(len(variants), 1, squeeze=False)[:, 0]
    for ax, (index, variant) in zip(axes, enumerate(variants), strict=True):
        ax.plot(path_xy[:, 0], path_xy[:, 1], color="0.6", lw=3, alpha=0.5, label="prescribed path")
        for r in series.robots:
            c = palette.series(r)
            dr = series.rows(variant, r)
            x, y = dr["x"].astype(float), dr["y"].astype(float)
            keep = along_path(x, y, step)
            ax.plot(x[keep], y[keep], color=c, lw=1.0, label=_robot(r))
            if len(x):
                ax.plot(x[-1], y[-1], "o", color=c, ms=4)
        ax.set_title(_panel_title(index, variant), **style.size(10))
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_ylabel("$y$ [m]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("$x$ [m]")
    legend(list(axes))
    _suptitle(fig, scenario, "robot paths over the prescribed path")
    return fig


def deviations(ts: Any, criterion_m: float, settle: float, scenario: str = "") -> Figure:
    """Fig. 3a: deviation e of every robot from its prescribed position [m] over time [s].

    Panels as Fig. 2's (same order, letters and robot colours). Under pose noise a follower's
    e is a band of noise as wide as the signal: followers are drawn translucent, beneath, and
    the leader opaque over them (zorder), so that no band hides it."""
    style = current()
    series = _Series(ts)
    variants = series.ordered()
    width = style.figure_width(9.0)
    panel, extra = (max(1.2, 0.4 * width), 1.0) if style.paper else (2.6, 0.6)
    fig = Figure(figsize=(width, panel * len(variants) + extra), layout="constrained")
    axes = fig.subplots(len(variants), 1, squeeze=False, sharex=True)[:, 0]
    for ax, (index, variant) in zip(axes, enumerate(variants), strict=True):
        for r in series.robots:
            dr = series.rows(variant, r)
            leader = r == 0
            _line(
                ax,
                dr["t"].astype(float),
                dr["formation_error"].astype(float),
                color=palette.series(r),
                lw=1.1 if leader else 0.8,
                alpha=1.0 if leader else 0.6,
                zorder=4 if leader else 2,
                label=_robot(r),
            )
        ax.axhline(criterion_m, color="k", ls="--", lw=0.8, zorder=5,
                   label=f"criterion {criterion_m:g} m")  # fmt: skip
        ax.axvspan(0, settle, color="0.85", alpha=0.5, lw=0, label="settling (excluded)")
        ax.set_ylabel("deviation $e$ [m]")
        ax.set_title(_panel_title(index, variant), **style.size(10))
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("$t$ [s]")
    legend(list(axes))
    _suptitle(fig, scenario, "deviation of each robot from its prescribed position")
    return fig


#: The columns of Fig. 3b.
_FIG3B = ("t", "psi_rate", "omega", "m_omega", "F_psi", "theta_omega", "theta_v", "m_v")


def heading_and_theta(ts: Any, robot: int = 0, scenario: str = "") -> Figure:
    """Fig. 3b: desired F_ψ vs measured ψ̇, and Θ vs the true disturbance m, for one robot
    of the adaptive variant (else of the first variant), its signals in the robot's colour.

    A panel whose signals the table does not hold (all NaN: a recording judged by ``formctl
    evaluate`` has poses only, a baseline has no Θ) is left out, and the figure says which and
    why; with none left it is a single note."""
    style = current()
    series = _Series(ts)
    variant = "adaptive" if "adaptive" in series.variants else series.ordered()[0]
    d = series.rows(variant, robot)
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
    shown = (
        rf"{_robot(robot)}'s heading rate and tuned $\Theta$, "
        f"{palette.VARIANT_TITLES.get(variant, variant)}"
    )
    width = style.figure_width(9.0)
    why = (
        "not recorded: "
        + " and ".join(left_out)
        + " (a recording holds poses only; Θ exists only with adaptation)"
    )
    if panels == 0:
        fig = Figure(figsize=(width, 1.5), layout="constrained")
        fig.text(0.5, 0.45, f"Fig. 3b: {why}.", ha="center", va="center", wrap=True)
        _suptitle(fig, scenario, shown)
        return fig
    panel, extra = (max(1.1, 0.36 * width), 1.4) if style.paper else (2.0, 1.0)
    fig = Figure(figsize=(width, extra + panel * panels), layout="constrained")
    color = palette.series(robot)
    axes = list(fig.subplots(panels, 1, sharex=True, squeeze=False)[:, 0])
    known = bool(np.isfinite(d["m_omega"]).any())  # m is known in simulation only
    if rate:
        ax1 = axes.pop(0)
        _line(ax1, t, d["psi_rate"], color="0.75", lw=0.5, label=r"measured $\dot\psi$ (filtered)")
        if known:  # the true rate ψ̇ = ω − m_ω of model (1)
            _line(ax1, t, d["omega"] - d["m_omega"], color="k", lw=0.9,
                  label=r"actual $\dot\psi = \omega - m_\omega$")  # fmt: skip
        _line(ax1, t, d["F_psi"], color=color, lw=1.0, ls="--",
              label=r"desired $F_\psi$")  # fmt: skip
        ax1.set_ylabel(r"heading rate $\dot\psi$, $F_\psi$ [rad/s]")
    if theta:
        ax2, ax3 = axes
        _line(ax2, t, d["theta_omega"], color=color, lw=0.8, label=r"tuned $\Theta_\omega$")
        _line(ax3, t, d["theta_v"], color=color, lw=0.8, label=r"tuned $\Theta_v$")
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
        if not style.paper:
            legend([ax])
    if style.paper:
        legend(drawn)
    if left_out:
        fig.supxlabel(f"Panels left out, {why}.", **style.size(8))
    _suptitle(fig, scenario, shown)
    return fig


def run_figures(
    ts: Any,
    path_xy: np.ndarray,
    criterion_m: float,
    settle: float,
    scenario: str,
    names: Sequence[str] | None = None,
) -> dict[str, Figure]:
    """The figures of one run (all of `RUN_FIGURES`, or those in ``names``), by file name.

    ts: the ``timeseries.csv`` table (columns or a DataFrame); path_xy (P, 2) [m] points along
    the path; criterion_m the formation criterion [m]; settle [s] the start of the steady
    regime; scenario the name every title starts with. Fig. 3b shows robot 1 (the first
    follower), or the leader when it is alone.
    """
    robot = 1 if len(set(np.asarray(ts["robot"]).tolist())) > 1 else 0
    makers = {
        "fig2_trajectories.png": lambda: trajectories(ts, path_xy, scenario),
        "fig3a_deviations.png": lambda: deviations(ts, criterion_m, settle, scenario),
        "fig3b_heading_theta.png": lambda: heading_and_theta(ts, robot, scenario),
    }
    wanted = [n for n, _ in RUN_FIGURES] if names is None else list(names)
    return {name: makers[name]() for name in wanted}
