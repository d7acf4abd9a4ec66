"""Metrics of a run and the verdict against the paper's criteria.

Every metric is a function of the true poses and the scenario alone (the true poses where the
backend knows them, the measured ones otherwise), so a simulated run, a robot drive with
``--truth`` and an external recording (`formctl evaluate`) are judged by one definition. Only
the steady regime t ≥ ``time.settle`` counts.

* **prescribed positions**: the metric keeps its own leader progress s_L, the arc length of the
  leader's *true* position projected on the path (one Newton step a tick, as the planner does
  with the measured one), and lays the formation out from it with the planner's geometry
  (`formctl.planning`): follower i at arc length s_L + forward_i on the lane left_i metres to
  the left of the path; the leader's own is its reference on the clock, the target point at
  ``trajectory.speed``·t. Sensor noise and delay therefore never enter the geometry
  (`formctl.kernels.place_robots`).
* **formation error** of follower i: ‖p_i − p*_i‖, its distance from its prescribed position.
  Given in metres and in % of ``formation.spacing``; the group's value is the worst
  follower's. A formation of one robot has neither followers nor neighbours: its formation and
  inter-robot distance metrics are None (not measured), ``formation_pass`` is None and its
  verdict is the path criterion's.
* **inter-robot distance error** of neighbours (i−1, i): | ‖p_i − p_{i−1}‖ − ‖p*_i − p*_{i−1}‖ |,
  against the distance between their places (the leader's at s_L), so a column on a curve
  (whose chord is shorter than its spacing along the path) shows no error from curvature alone.
* **path deviation** of robot i: distance from its lane (the path, or the parallel curve at its
  lateral offset), found by projecting p_i on the lane from its place's arc length.
* **leader tracking error**: the leader's distance from its reference on the clock.
* **controller tracking error** of follower i: ‖p_i − x_ri‖, the distance from the reference the
  controller chased, placed from the leader's *measured* pose. It shows what sensor noise and
  delay do to the references; it is no verdict, and a recording, which cannot know what the
  controller chased, has none.
* **settle time**: the time after which the group formation error and path deviation stay within
  the criteria to the end of the run (evaluated over the whole run, transient included); none
  for a diverged variant or one that never settles.
* **Θ residual**: |Θ − m| per channel, how well the fast contour tracks the disturbance (eq. 11).

A variant with no tick in the steady regime (a run stopped before ``time.settle``) or that
diverged has no error metrics (None) and does not pass; a diverged one has ``diverged_at_s``.

Maxima and RMS are accumulated block by block (`MetricAccumulator`, one compiled pass per block,
`formctl.kernels.block_metrics`), or tick by tick inside the fused simulator loop when no time
series is kept; both call the same compiled `formctl.kernels.metrics_variant`, so a run, a sweep,
a drive and an evaluated recording share one implementation. A variant that diverged counts
only up to its divergence.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[Any]  # float arrays; shapes are in the docstrings

#: Rows of the accumulators (`formctl.kernels.tick_metrics`): formation error, path deviation,
#: |Θ_v − m_v|, |Θ_ω − m_ω|, inter-robot distance error, controller tracking error.
QUANTITIES = 6


class MetricAccumulator:
    """Accumulates the metrics of B variants of N robots over blocks of ticks.

    The per-tick evaluation is one compiled pass (`formctl.kernels.block_metrics`); this class
    holds its running maxima, sums of squares and counts and turns them into the summary.
    """

    def __init__(self, batch: int, robots: int, spacing: Array, criteria: Array, dt: float):
        """spacing (B,) [m]; criteria (B, 2): formation error [%], path deviation [m]."""
        self.robots = robots
        self.spacing = np.ascontiguousarray(spacing, dtype=float)
        self.criteria = np.ascontiguousarray(criteria, dtype=float)
        self.dt = dt
        self.peak = np.zeros((QUANTITIES, batch, robots))
        self.sumsq = np.zeros((QUANTITIES, batch, robots))
        self.count = np.zeros(batch, np.int64)
        self.last_violation = np.full(batch, -1, np.int64)
        self.ticks_seen = 0
        self.m_known = True  # False when the backend cannot know m (real robots)
        self.chased_known = True  # False when the references chased are unknown (recordings)

    def _rms(self, q: int) -> Array:
        return np.sqrt(self.sumsq[q] / np.maximum(self.count, 1)[:, None])

    def followers(self, values: Array) -> Array:
        """The formation columns of (B, N) values: followers, or the lone leader."""
        return values[:, 1:] if self.robots > 1 else values

    def summary(
        self, diverged: NDArray[np.bool_], diverged_at: Array, adaptive: NDArray[np.bool_]
    ) -> list[dict[str, object]]:
        """One dict of group metrics per variant, with the verdict."""
        out: list[dict[str, object]] = []
        form_peak = self.followers(self.peak[0]).max(axis=1)
        form_rms = np.sqrt(np.mean(self.followers(self._rms(0)) ** 2, axis=1))
        path_peak = self.peak[1].max(axis=1)
        path_rms = np.sqrt(np.mean(self._rms(1) ** 2, axis=1))
        inter_peak = self.peak[4].max(axis=1)
        res_peak = self.peak[2:4].max(axis=2)  # (2, B)
        res_rms = np.sqrt(np.mean(np.stack([self._rms(2), self._rms(3)]) ** 2, axis=2))
        chased_peak = self.followers(self.peak[5]).max(axis=1)
        for b in range(len(self.spacing)):
            sp = float(self.spacing[b])
            d = bool(diverged[b])
            settled = (not d) and self.last_violation[b] < self.ticks_seen - 1
            ad = bool(adaptive[b]) and self.m_known
            fe_pct = 100 * float(form_peak[b]) / sp
            row: dict[str, object] = {
                "formation_error_max_m": float(form_peak[b]),
                "formation_error_rms_m": float(form_rms[b]),
                "formation_error_max_pct": fe_pct,
                "formation_error_rms_pct": 100 * float(form_rms[b]) / sp,
                "interdistance_error_max_m": float(inter_peak[b]),
                "interdistance_error_max_pct": 100 * float(inter_peak[b]) / sp,
                "path_deviation_max_m": float(path_peak[b]),
                "path_deviation_rms_m": float(path_rms[b]),
                "leader_tracking_error_max_m": float(self.peak[0, b, 0]),
                "controller_tracking_error_max_m": (
                    float(chased_peak[b]) if self.chased_known else None
                ),
                "controller_tracking_error_max_pct": (
                    100 * float(chased_peak[b]) / sp if self.chased_known else None
                ),
                "settle_time_s": float((self.last_violation[b] + 1) * self.dt) if settled else None,
                "theta_residual_v_max": float(res_peak[0, b]) if ad else None,
                "theta_residual_omega_max": float(res_peak[1, b]) if ad else None,
                "theta_residual_v_rms": float(res_rms[0, b]) if ad else None,
                "theta_residual_omega_rms": float(res_rms[1, b]) if ad else None,
                "steady_ticks": int(self.count[b]),
                "diverged": d,
                "diverged_at_s": float(diverged_at[b]) if d else None,
            }
            if self.count[b] == 0 or d:
                # Stopped before the steady regime, or diverged: the errors until then say
                # nothing about the steady regime, and a mean over points must not see them.
                for key in row:
                    if key.endswith(("_m", "_pct")) or key.startswith("theta_residual"):
                        row[key] = None
            judged = self.count[b] > 0 and not d
            formation_pass = judged and fe_pct <= self.criteria[b, 0]
            path_pass = judged and float(path_peak[b]) <= self.criteria[b, 1]
            alone = self.robots == 1  # a formation of one: no formation to judge
            if alone:
                for key in row:
                    if key.startswith(
                        ("formation_error", "interdistance_error", "controller_tracking")
                    ):
                        row[key] = None
            row["formation_pass"] = None if alone else bool(formation_pass)
            row["path_pass"] = bool(path_pass)
            row["pass"] = bool(path_pass if alone else formation_pass and path_pass)
            out.append(row)
        return out

    def per_robot(self) -> dict[str, Array]:
        """(B, N) arrays of per-robot metrics: the distance from the prescribed position (for the
        leader from its reference on the clock), the path deviation, the Θ residuals."""
        return {
            "position_error_max_m": self.peak[0],
            "position_error_rms_m": self._rms(0),
            "path_deviation_max_m": self.peak[1],
            "path_deviation_rms_m": self._rms(1),
            "theta_residual_v_max": self.peak[2],
            "theta_residual_omega_max": self.peak[3],
        }
