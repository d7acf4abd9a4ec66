"""Metrics of a run and the verdict against the paper's criteria.

Definitions (every error is evaluated on the true poses where the backend knows them, on the
measured ones otherwise, and only in the steady regime t ≥ ``time.settle``):

* **formation error** of follower i: ‖p_i − p_ri‖, the distance from its prescribed position,
  which `formctl.planning` places from the leader's progress along the path. Given in metres and
  in % of ``formation.spacing``. The group's value is the worst follower's. A lone leader has no
  followers; its own tracking error stands in.
* **inter-robot distance error** of neighbours (i−1, i): | ‖p_i − p_{i−1}‖ − ‖p_ri − p_r,i−1‖ |,
  measured against the *prescribed* distance, so a column on a curve (whose chord is shorter
  than its spacing along the path) shows no error from curvature alone.
* **path deviation** of robot i: distance from its lane (the path, or the parallel curve at its
  lateral offset), found by projecting p_i on the lane.
* **settle time**: the time after which the group formation error and path deviation stay within
  the criteria to the end of the run (evaluated over the whole run, transient included).
* **Θ residual**: |Θ − m| per channel, how well the fast contour tracks the disturbance (eq. 11).

Maxima and RMS are accumulated block by block (`MetricAccumulator`), so sweeps need not keep
time series.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from formctl.trajectory import PathTable

Array = NDArray[np.float64]


def path_deviation(
    paths: PathTable, path_index: Array, left: Array, x: Array, y: Array, s_ref: Array
) -> Array:
    """|distance| of positions (T, B, N) from their lanes, projecting from s_ref guesses [m]."""
    _, d = paths.project(x, y, s_ref, path_index[:, None], left, iterations=3)
    return np.abs(d)


def interdistance_error(x: Array, y: Array, xr: Array, yr: Array) -> Array:
    """(T, B, N−1): actual minus prescribed distance of neighbours (i−1, i), absolute [m]."""
    actual = np.hypot(np.diff(x, axis=-1), np.diff(y, axis=-1))
    prescribed = np.hypot(np.diff(xr, axis=-1), np.diff(yr, axis=-1))
    return np.abs(actual - prescribed)


@dataclass
class _Stat:
    """Running max / sum of squares / count over the tick axis, shaped like one tick."""

    shape: tuple[int, ...]
    peak: Array = field(init=False)
    sumsq: Array = field(init=False)
    count: Array = field(init=False)

    def __post_init__(self) -> None:
        self.peak = np.zeros(self.shape)
        self.sumsq = np.zeros(self.shape)
        self.count = np.zeros(self.shape[:1])

    def add(self, values: Array, mask: NDArray[np.bool_]) -> None:
        """values (T, B, …); mask (T, B) selects the ticks that count."""
        m = mask.reshape(mask.shape + (1,) * (values.ndim - 2))
        v = np.where(m, values, 0.0)
        self.peak = np.maximum(self.peak, v.max(axis=0))
        self.sumsq += (v * v).sum(axis=0)
        self.count += mask.sum(axis=0)

    def rms(self) -> Array:
        c = np.maximum(self.count, 1).reshape(self.count.shape + (1,) * (self.peak.ndim - 1))
        return np.sqrt(self.sumsq / c)


class MetricAccumulator:
    """Accumulates the metrics of B variants of N robots over blocks of ticks."""

    def __init__(self, batch: int, robots: int, spacing: Array, criteria: Array, dt: float):
        """spacing (B,) [m]; criteria (B, 2): formation error [%], path deviation [m]."""
        self.robots = robots
        self.spacing = np.asarray(spacing, float)
        self.criteria = np.asarray(criteria, float)
        self.dt = dt
        self.tracking = _Stat((batch, robots))
        self.path = _Stat((batch, robots))
        self.inter = _Stat((batch, max(robots - 1, 1)))
        self.residual = _Stat((batch, robots, 2))
        self.last_violation = np.full(batch, -1)
        self.ticks_seen = 0

    def add(
        self,
        k0: int,
        steady: NDArray[np.bool_],
        alive: NDArray[np.bool_],
        tracking: Array,
        path: Array,
        inter: Array,
        residual: Array,
    ) -> None:
        """One block starting at tick k0. steady (T,), alive (T, B); errors (T, B, …)."""
        mask = steady[:, None] & alive
        self.tracking.add(tracking, mask)
        self.path.add(path, mask)
        if self.robots > 1:
            self.inter.add(inter, mask)
        self.residual.add(residual, mask)
        group_form = (tracking[..., 1:] if self.robots > 1 else tracking).max(axis=-1)
        pct = 100.0 * group_form / self.spacing
        bad = (pct > self.criteria[:, 0]) | (path.max(axis=-1) > self.criteria[:, 1])
        bad &= alive
        ticks = k0 + np.arange(len(steady))[:, None]
        hit = np.where(bad, ticks, -1).max(axis=0)
        self.last_violation = np.maximum(self.last_violation, hit)
        self.ticks_seen = k0 + len(steady)

    def summary(
        self, diverged: NDArray[np.bool_], diverged_at: Array, adaptive: NDArray[np.bool_]
    ) -> list[dict[str, object]]:
        """One dict of group metrics per variant, with the verdict."""
        out: list[dict[str, object]] = []
        f = slice(1, None) if self.robots > 1 else slice(0, 1)
        tr_peak, tr_rms = self.tracking.peak, self.tracking.rms()
        res_peak, res_rms = self.residual.peak, self.residual.rms()
        for b in range(len(self.spacing)):
            fe_max = float(tr_peak[b, f].max())
            fe_rms = float(np.sqrt(np.mean(tr_rms[b, f] ** 2)))
            pd_max = float(self.path.peak[b].max())
            pd_rms = float(np.sqrt(np.mean(self.path.rms()[b] ** 2)))
            sp = float(self.spacing[b])
            settled = self.last_violation[b] < self.ticks_seen - 1
            d = bool(diverged[b])
            row: dict[str, object] = {
                "formation_error_max_m": fe_max,
                "formation_error_rms_m": fe_rms,
                "formation_error_max_pct": 100 * fe_max / sp,
                "formation_error_rms_pct": 100 * fe_rms / sp,
                "interdistance_error_max_m": float(self.inter.peak[b].max()),
                "interdistance_error_max_pct": 100 * float(self.inter.peak[b].max()) / sp,
                "path_deviation_max_m": pd_max,
                "path_deviation_rms_m": pd_rms,
                "leader_tracking_error_max_m": float(tr_peak[b, 0]),
                "settle_time_s": (self.last_violation[b] + 1) * self.dt if settled else None,
                "theta_residual_v_max": float(res_peak[b, :, 0].max()) if adaptive[b] else None,
                "theta_residual_omega_max": float(res_peak[b, :, 1].max()) if adaptive[b] else None,
                "theta_residual_v_rms": float(np.sqrt(np.mean(res_rms[b, :, 0] ** 2)))
                if adaptive[b]
                else None,
                "theta_residual_omega_rms": float(np.sqrt(np.mean(res_rms[b, :, 1] ** 2)))
                if adaptive[b]
                else None,
                "diverged": d,
                "diverged_at_s": float(diverged_at[b]) if d else None,
            }
            row["formation_pass"] = (not d) and row["formation_error_max_pct"] <= self.criteria[b, 0]  # type: ignore[operator]
            row["path_pass"] = (not d) and pd_max <= self.criteria[b, 1]
            row["pass"] = bool(row["formation_pass"] and row["path_pass"])
            row["formation_pass"] = bool(row["formation_pass"])
            row["path_pass"] = bool(row["path_pass"])
            out.append(row)
        return out

    def per_robot(self) -> dict[str, Array]:
        """(B, N) arrays of per-robot metrics."""
        return {
            "tracking_error_max_m": self.tracking.peak,
            "tracking_error_rms_m": self.tracking.rms(),
            "path_deviation_max_m": self.path.peak,
            "path_deviation_rms_m": self.path.rms(),
            "theta_residual_v_max": self.residual.peak[..., 0],
            "theta_residual_omega_max": self.residual.peak[..., 1],
        }
