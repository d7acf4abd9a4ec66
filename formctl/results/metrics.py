"""The metric table: one row per group metric of a variant (`METRICS`: key, label, unit,
criterion, which way is better), and the facts around it (the outcome fields, the figures of a
run folder, what a run's poses can be measured on and which of those leave it UNVERIFIED).

The CLI's comparison table, the report, the sweep analysis and the figures all take their
names, labels, units and criteria from here. Adding a metric means one row here plus its
computation in `formctl.loop.metrics`; the summary models of `formctl.results.schema` grow the
field by themselves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from formctl.scenario import CriteriaConfig

Better = Literal["lower", "higher"]


@dataclass(frozen=True)
class Metric:
    """One group metric of a variant, as ``summary.json`` ``variants.<name>.<key>`` holds it.

    ``unit`` is the unit as printed after a value ("%" is % of ``formation.spacing``);
    ``axis`` is the figure axis label (default ``"<label> [<unit>]"``); ``criterion`` the key of
    `formctl.scenario.CriteriaConfig` the metric is judged by, if any; ``table`` puts it in the
    run comparison table (CLI and report); ``ratio`` shows baseline/adaptive there; ``brief``
    puts it in `formctl run --json` and the report's index.
    """

    key: str
    label: str
    unit: str
    criterion: str | None = None
    table: bool = False
    ratio: bool = False
    brief: bool = False
    better: Better = "lower"
    axis_label: str | None = None

    @property
    def axis(self) -> str:
        """The label of a figure axis: ``"path deviation, max [m]"``."""
        return self.axis_label or f"{self.label} [{self.unit}]"

    def fmt(self, value: Any) -> str:
        """``value`` to 4 significant digits with the unit; "—" when there is none."""
        if value is None or isinstance(value, bool):
            return "—"
        try:
            v = float(value)
        except (TypeError, ValueError):
            return "—"
        return f"{v:.4g} {self.unit}" if math.isfinite(v) else "—"


#: The group metrics of a variant, in the order ``summary.json`` and ``metrics.csv`` hold them.
METRICS: tuple[Metric, ...] = (
    Metric("formation_error_max_m", "formation error, max", "m"),
    Metric("formation_error_rms_m", "formation error, RMS", "m"),
    Metric(
        "formation_error_max_pct",
        "formation error, max",
        "%",
        criterion="formation_error_pct",
        table=True,
        ratio=True,
        brief=True,
        axis_label="formation error, max [% of spacing]",
    ),
    Metric(
        "formation_error_rms_pct",
        "formation error, RMS",
        "%",
        table=True,
        ratio=True,
        brief=True,
        axis_label="formation error, RMS [% of spacing]",
    ),
    Metric("interdistance_error_max_m", "inter-robot distance error, max", "m"),
    Metric(
        "interdistance_error_max_pct",
        "inter-robot distance error, max",
        "%",
        table=True,
        ratio=True,
        brief=True,
    ),
    Metric(
        "path_deviation_max_m",
        "path deviation, max",
        "m",
        criterion="path_deviation_m",
        table=True,
        ratio=True,
        brief=True,
    ),
    Metric("path_deviation_rms_m", "path deviation, RMS", "m", table=True, ratio=True, brief=True),
    Metric(
        "leader_tracking_error_max_m", "leader tracking error, max", "m", table=True, ratio=True
    ),
    # The follower against the reference the controller chased (placed from the leader's
    # measured pose): what sensor noise and delay do to the references, never the verdict.
    Metric("controller_tracking_error_max_m", "controller tracking error, max", "m"),
    Metric(
        "controller_tracking_error_max_pct",
        "controller tracking error, max",
        "%",
        axis_label="controller tracking error, max [% of spacing]",
    ),
    Metric("settle_time_s", "settle time", "s", table=True, brief=True),
    Metric(
        "theta_residual_v_max",
        "|Θ − m| max, v",
        "m/s",
        table=True,
        axis_label="|Θ_v − m_v| max [m/s]",
    ),
    Metric(
        "theta_residual_omega_max",
        "|Θ − m| max, ω",
        "rad/s",
        table=True,
        axis_label="|Θ_ω − m_ω| max [rad/s]",
    ),
    Metric("theta_residual_v_rms", "|Θ − m| RMS, v", "m/s", axis_label="|Θ_v − m_v| RMS [m/s]"),
    Metric(
        "theta_residual_omega_rms",
        "|Θ − m| RMS, ω",
        "rad/s",
        axis_label="|Θ_ω − m_ω| RMS [rad/s]",
    ),
)
BY_KEY: dict[str, Metric] = {m.key: m for m in METRICS}
TABLE: tuple[Metric, ...] = tuple(m for m in METRICS if m.table)
BRIEF: tuple[Metric, ...] = tuple(m for m in METRICS if m.brief)
#: metric key → criteria key, for the metrics the paper's criteria judge.
JUDGED: dict[str, str] = {m.key: m.criterion for m in METRICS if m.criterion}
#: The variant fields beside the metrics: how the verdict came about.
OUTCOME = ("steady_ticks", "diverged", "diverged_at_s", "formation_pass", "path_pass", "pass")
#: (file, caption) of a run folder's figures, after the paper's (`formctl.figures.run` draws them).
RUN_FIGURES: tuple[tuple[str, str], ...] = (
    ("fig2_trajectories.png", "Fig. 2 — trajectories without (a) and with (b) the tuned Θ"),
    ("fig3a_deviations.png", "Fig. 3a — deviation of each robot from its prescribed position"),
    ("fig3b_heading_theta.png", "Fig. 3b — heading rate F_ψ vs ψ̇, and Θ against the true m"),
)
#: The sweep's default metric.
DEFAULT_METRIC = "path_deviation_max_m"
#: What a run's metrics can be measured on (``summary.json`` ``poses``): the simulator's true
#: poses, an overhead camera (`formctl track`), the emulated robots' true poses (`formctl
#: emulate --tracker`), an untagged tracker stream by transport, the robots' odometry, or an
#: external recording (`formctl evaluate`, its source in ``summary.json`` ``recording``).
POSES = ("sim-true", "camera", "emulator", "udp", "file", "stdin", "odometry", "recording")
#: Pose kinds whose verdict is UNVERIFIED, with the one line saying why.
UNVERIFIED: dict[str, str] = {
    "odometry": "measured on odometry alone, which cannot see wheel slip: the controller is "
    "judged by its own belief; give --truth (a camera or motion-capture stream) to verify",
}


def unverified(poses: str | None, reason: str | None = None) -> str | None:
    """Why a run whose metrics were measured on ``poses`` has no verdict (None: it has one):
    ``reason`` when the run gives one (``summary.json`` ``unverified``: a recording missing
    poses, `formctl.experiments.evaluate`), else the pose kind's (`UNVERIFIED`)."""
    return reason or UNVERIFIED.get(poses or "")


def default_criteria() -> dict[str, float]:
    """The paper's criteria (`formctl.scenario.CriteriaConfig` defaults)."""
    return CriteriaConfig().model_dump()


def metric(key: str) -> Metric:
    """The row of ``key``; a metric not in the table gets a plain row named by its key."""
    return BY_KEY.get(key) or Metric(key, key.replace("_", " "), "")
