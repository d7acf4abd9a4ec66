"""Per-tick recording into preallocated block buffers, metrics per block, DataFrame at the end.

Each tick writes a few (B, N) slices into a buffer of `BLOCK` ticks. When the buffer is full the
block's errors are computed in one vectorised pass (`formctl.metrics`) and accumulated; the block
is kept for the time series only when asked (single runs), so a sweep of thousands of variants
needs memory for one block, not for the whole run.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from formctl.metrics import MetricAccumulator, interdistance_error, path_deviation
from formctl.trajectory import PathTable

Array = NDArray[np.float64]

BLOCK = 256

#: Columns of timeseries.csv after t, variant, robot (units in the README).
COLUMNS = (
    "x", "y", "psi", "x_ref", "y_ref", "psi_ref", "v", "omega", "theta_v", "theta_omega",
    "m_v", "m_omega", "F_psi", "psi_rate", "formation_error", "path_deviation",
)
_RAW = COLUMNS[:14] + ("s_ref",)


class Recorder:
    """Records B variants × N robots for up to ``ticks`` ticks.

    paths/path_index/left: the lanes, for path deviation; spacing (B,) [m]; criteria (B, 2);
    settle [s]; keep: keep the full time series (else metrics only).
    """

    def __init__(
        self,
        batch: int,
        robots: int,
        ticks: int,
        dt: float,
        settle: float,
        paths: PathTable,
        path_index: Array,
        left: Array,
        spacing: Array,
        criteria: Array,
        keep: bool = True,
    ):
        self.batch, self.robots, self.ticks, self.dt = batch, robots, ticks, dt
        self.settle = settle
        self.paths, self.path_index, self.left = paths, np.asarray(path_index), left
        self.keep = keep
        self.metrics = MetricAccumulator(batch, robots, spacing, criteria, dt)
        self._buf = {c: np.zeros((BLOCK, batch, robots)) for c in _RAW}
        self._t = np.zeros(BLOCK)
        self._alive = np.ones((BLOCK, batch), bool)
        self._n = 0
        self._k0 = 0
        self._blocks: list[dict[str, Array]] = []
        self.recorded = 0

    def record(
        self,
        t: float,
        poses: Array,
        ref_x: Array,
        ref_y: Array,
        ref_s: Array,
        psi_ref: Array,
        u: Array,
        theta: Array,
        m: Array | None,
        F_psi: Array,
        psi_rate: Array,
        alive: NDArray[np.bool_],
    ) -> None:
        """One tick: poses (B, N, 3) (true where known), references and controller output."""
        j, b = self._n, self._buf
        self._t[j] = t
        b["x"][j] = poses[..., 0]
        b["y"][j] = poses[..., 1]
        b["psi"][j] = poses[..., 2]
        b["x_ref"][j] = ref_x
        b["y_ref"][j] = ref_y
        b["s_ref"][j] = ref_s
        b["psi_ref"][j] = psi_ref
        b["v"][j] = u[..., 0]
        b["omega"][j] = u[..., 1]
        b["theta_v"][j] = theta[..., 0]
        b["theta_omega"][j] = theta[..., 1]
        if m is None:
            b["m_v"][j] = np.nan
            b["m_omega"][j] = np.nan
        else:
            b["m_v"][j] = m[..., 0]
            b["m_omega"][j] = m[..., 1]
        b["F_psi"][j] = F_psi
        b["psi_rate"][j] = psi_rate
        self._alive[j] = alive
        self._n += 1
        self.recorded += 1
        if self._n == BLOCK:
            self.flush()

    def flush(self) -> None:
        """Evaluate and (optionally) keep the buffered ticks."""
        n = self._n
        if n == 0:
            return
        b = {c: a[:n] for c, a in self._buf.items()}
        t = self._t[:n]
        dx, dy = b["x"] - b["x_ref"], b["y"] - b["y_ref"]
        tracking = np.hypot(dx, dy)
        pdev = path_deviation(self.paths, self.path_index, self.left, b["x"], b["y"], b["s_ref"])
        inter = interdistance_error(b["x"], b["y"], b["x_ref"], b["y_ref"])
        residual = np.abs(np.stack([b["theta_v"] - b["m_v"], b["theta_omega"] - b["m_omega"]], -1))
        residual = np.nan_to_num(residual, nan=0.0)
        alive = self._alive[:n]
        self.metrics.add(self._k0, t >= self.settle - 1e-12, alive, tracking, pdev, inter,
                         residual)
        if self.keep:
            block = {c: b[c].copy() for c in COLUMNS[:14]}
            block["formation_error"] = tracking
            block["path_deviation"] = pdev
            block["t"] = t.copy()
            block["alive"] = alive.copy()
            self._blocks.append(block)
        self._k0 += n
        self._n = 0

    def dataframe(self, variants: list[str]) -> pd.DataFrame:
        """The kept time series: one row per tick per variant per robot, ticks of a diverged
        variant after its divergence left out. Columns: t, variant, robot, then `COLUMNS`."""
        self.flush()
        if not self._blocks:
            return pd.DataFrame(columns=["t", "variant", "robot", *COLUMNS])
        t = np.concatenate([blk["t"] for blk in self._blocks])
        alive = np.concatenate([blk["alive"] for blk in self._blocks])  # (T, B)
        cols = {c: np.concatenate([blk[c] for blk in self._blocks]) for c in COLUMNS}
        T, B, N = cols["x"].shape
        # Row order: variant, then tick, then robot.
        order = (1, 0, 2)
        keep = np.broadcast_to(alive[:, :, None], (T, B, N)).transpose(order).ravel()
        data: dict[str, object] = {
            "t": np.broadcast_to(t[:, None, None], (T, B, N)).transpose(order).ravel()[keep],
            "variant": np.asarray(variants, dtype=object)[
                np.broadcast_to(np.arange(B)[None, :, None], (T, B, N)).transpose(order).ravel()
            ][keep],
            "robot": np.broadcast_to(np.arange(N)[None, None, :], (T, B, N))
            .transpose(order)
            .ravel()[keep],
        }
        for c in COLUMNS:
            data[c] = cols[c].transpose(order).ravel()[keep]
        return pd.DataFrame(data)
