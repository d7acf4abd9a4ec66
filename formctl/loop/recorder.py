"""Per-tick recording into preallocated block buffers, metrics per block, a table at the end.

Each tick writes a few (B, N) slices into a buffer of `BLOCK` ticks. When the buffer is full the
block's errors are computed in one vectorised pass (`formctl.loop.metrics`) and accumulated;
the block is kept for the time series only when asked (single runs), so a sweep of thousands
of variants needs memory for one block, not for the whole run.

Without a time series the fused simulator loop records nothing at all: it accumulates each
tick's metrics in place (`accumulators`, `formctl.kernels.tick_metrics`, the same pass the
block evaluation makes per tick) and the buffer is never allocated — a 1000-variant sweep no
longer writes and re-reads 17 channels × every tick (≈ 2 GB of memory traffic) to keep a few
maxima.

A pose recorded as NaN (a drive's ground truth that went stale for a tick) is unknown: that
tick of that variant is left out of the metrics, and its error columns are NaN too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl import kernels
from formctl.controller import ControlOutput
from formctl.loop.columns import CHANNELS, COLUMNS
from formctl.loop.metrics import MetricAccumulator
from formctl.planning import References
from formctl.trajectory import PathTable

Array = NDArray[Any]  # float arrays; shapes are in the docstrings

_CSV = [CHANNELS.index(c) for c in COLUMNS]


class Recorder:
    """Records B variants × N robots, in blocks of ``block`` ticks.

    paths/path_index: the paths; offsets (B, N, 2) [forward, left] the formation's places and
    speed (B,) [m/s] the target point's, from which the metrics place every robot's prescribed
    position (`formctl.kernels.place_robots`); spacing (B,) [m]; criteria (B, 2); settle [s];
    keep: keep the full time series (else metrics only). ``buf`` (C, block, B, N),
    ``t`` (block,) and ``alive`` (block, B) are filled tick by tick, by `record` or by the
    fused simulator loop (through `slots` and `filled`), and evaluated by `flush`.
    """

    def __init__(
        self,
        batch: int,
        robots: int,
        dt: float,
        settle: float,
        paths: PathTable,
        path_index: Array,
        offsets: Array,
        speed: Array,
        spacing: Array,
        criteria: Array,
        keep: bool = True,
        block: int = 256,
    ):
        self.batch, self.robots, self.dt = batch, robots, dt
        self.settle = settle
        self.paths = paths
        index = np.asarray(path_index, np.intp)
        offsets = np.asarray(offsets, dtype=float)
        # The metric's own planner arrays: its leader progress follows the true poses.
        self.places = kernels.PlanArrays(
            paths.rows(index),
            np.ascontiguousarray(speed, dtype=float),
            np.ascontiguousarray(paths.length[index], dtype=float),
            np.ascontiguousarray(offsets[..., 0]),
            np.ascontiguousarray(offsets[..., 1]),
            np.zeros(batch),
        )
        self.place = np.zeros((7, batch, robots))
        self.keep = keep
        self.block = block
        self.metrics = MetricAccumulator(batch, robots, spacing, criteria, dt)
        # Allocated when first written (`record`, `slots`): the fused loop without a time
        # series never does (`accumulators`).
        self.buf = np.zeros((kernels.CHANNELS, block if keep else 0, batch, robots))
        self._acc: kernels.MetricArrays | None = None
        self.t = np.zeros(block)
        self.alive = np.ones((block, batch), bool)
        self.n = 0
        self._k0 = 0
        self._blocks: list[tuple[Array, Array, Array]] = []

    def record(
        self,
        t: float,
        poses: Array,
        ref: References,
        out: ControlOutput,
        m: Array | None,
    ) -> None:
        """One tick: poses (B, N, 3) (true where known), references, controller output and the
        disturbance m (B, N, 2) over the coming period (None when unknown)."""
        j, b = self.n, self._buffer()
        self.t[j] = t
        b[kernels.C_X : kernels.C_PSI + 1, j] = poses.transpose(2, 0, 1)
        b[kernels.C_XREF, j] = ref.x
        b[kernels.C_YREF, j] = ref.y
        b[kernels.C_SREF, j] = ref.s
        b[kernels.C_PSIREF, j] = out.psi_ref
        b[kernels.C_V : kernels.C_OMEGA + 1, j] = out.u.transpose(2, 0, 1)
        b[kernels.C_THV : kernels.C_THW + 1, j] = out.theta.transpose(2, 0, 1)
        if m is None:
            b[kernels.C_MV : kernels.C_MW + 1, j] = np.nan
            self.metrics.m_known = False
        else:
            b[kernels.C_MV : kernels.C_MW + 1, j] = m.transpose(2, 0, 1)
        b[kernels.C_FPSI, j] = out.F_psi
        b[kernels.C_PSIRATE, j] = out.psi_rate
        self.alive[j] = ~out.diverged
        self.filled(1)

    @property
    def room(self) -> int:
        """Ticks the buffer takes before it is evaluated (`flush`)."""
        return self.block - self.n

    def slots(self) -> tuple[Array, Array, Array]:
        """The free part of the buffer, for a writer that records ticks in place (the fused
        loop, `formctl.loop.fused`): views (C, room, B, N) channels `kernels.C_*`,
        (room,) tick times [s], (room, B) alive. Call `filled` with the ticks written."""
        j = self.n
        return self._buffer()[:, j:], self.t[j:], self.alive[j:]

    def _buffer(self) -> Array:
        if self.buf.shape[1] == 0:
            self.buf = np.zeros((kernels.CHANNELS, self.block, self.batch, self.robots))
        return self.buf

    def accumulators(self) -> kernels.MetricArrays:
        """The metric accumulators as the fused loop's kernels fill them in place when they
        record nothing (``keep`` false); call `accumulated` with the ticks it ran."""
        if self._acc is None:
            mt, shape = self.metrics, (self.batch, self.robots)
            self._acc = kernels.MetricArrays(
                float(self.settle), mt.spacing, mt.criteria, self.places, self.place, mt.peak,
                mt.sumsq, mt.count, mt.last_violation, np.zeros(shape), np.zeros(shape),
                np.ones(self.batch, bool), np.zeros(shape), np.zeros(shape),
            )  # fmt: skip
        return self._acc

    def accumulated(self, ticks: int) -> None:
        """Account for ``ticks`` ticks whose metrics the fused loop accumulated in place."""
        self.metrics.ticks_seen = ticks
        self._k0 = ticks

    def filled(self, ticks: int) -> None:
        """Account for ``ticks`` ticks written into the buffer; a full buffer is evaluated."""
        self.n += ticks
        if self.n == self.block:
            self.flush()

    def flush(self) -> None:
        """Evaluate (and, if kept, store) the buffered ticks."""
        n = self.n
        if n == 0:
            return
        t = self.t[:n]
        alive = self.alive[:n]
        mt = self.metrics
        b = self.buf
        pose = b[kernels.C_X : kernels.C_PSI + 1, :n]  # (3, n, B, N) view
        unknown = np.asarray(~np.isfinite(pose).all(axis=0))  # (n, B, N)
        counted = alive
        if unknown.any():  # the kernel sees the references there, and does not count the tick
            pose[0][unknown] = b[kernels.C_XREF, :n][unknown]
            pose[1][unknown] = b[kernels.C_YREF, :n][unknown]
            pose[2][unknown] = 0.0
            counted = alive & ~unknown.any(axis=2)
        kernels.block_metrics(
            b, n, self._k0, t, t >= self.settle - 1e-9, counted, mt.spacing, mt.criteria,
            self.paths.kernel_args(), self.places, self.place, mt.peak, mt.sumsq, mt.count,
            mt.last_violation,
        )  # fmt: skip
        if unknown.any():
            for c in (kernels.C_X, kernels.C_Y, kernels.C_PSI, kernels.C_FORM, kernels.C_PATH):
                b[c, :n][unknown] = np.nan
        mt.ticks_seen = self._k0 + n
        if self.keep:
            self._blocks.append((t.copy(), alive.copy(), self.buf[_CSV, :n].copy()))
        self._k0 += n
        self.n = 0

    def columns(self, variants: list[str]) -> dict[str, Array]:
        """The kept time series as columns (`formctl.results.table.Columns`): one row per tick
        per variant per robot, ticks of a diverged variant after its divergence left out.
        Columns: t [s], variant (names), robot (index), then `COLUMNS`."""
        self.flush()
        if not self._blocks:
            empty = np.zeros(0)
            return {"t": empty, "variant": np.zeros(0, dtype=object), "robot": np.zeros(0, int)} | {
                c: empty for c in COLUMNS
            }
        t = np.concatenate([blk[0] for blk in self._blocks])
        alive = np.concatenate([blk[1] for blk in self._blocks])  # (T, B)
        data = np.concatenate([blk[2] for blk in self._blocks], axis=1)  # (C, T, B, N)
        C, T, B, N = data.shape
        # Row order: variant, then tick, then robot.
        keep = np.broadcast_to(alive.T[:, :, None], (B, T, N)).ravel()
        rows = data.transpose(0, 2, 1, 3).reshape(C, -1)[:, keep]
        frame: dict[str, Array] = {
            "t": np.broadcast_to(t[None, :, None], (B, T, N)).ravel()[keep],
            "variant": np.repeat(np.asarray(variants, dtype=object), T * N)[keep],
            "robot": np.broadcast_to(np.arange(N)[None, None, :], (B, T, N)).ravel()[keep],
        }
        for i, c in enumerate(COLUMNS):
            frame[c] = rows[i]
        return frame

    def dataframe(self, variants: list[str]) -> Any:
        """`columns` as a pandas DataFrame (pandas is imported here, for the figures)."""
        import pandas as pd

        return pd.DataFrame(self.columns(variants))


class TickRows:
    """A tick of every variant as rows of timeseries.csv: (B, N, C) in `COLUMNS` order,
    formation error and path deviation included, for a live view of a running loop.

    Called with what the loop hands its recorder (`Recorder.record`) at the ticks to be shown,
    not necessarily every tick: ``rec`` is a `Recorder` of one-tick blocks that keeps no time
    series, beside the run's, which it never touches. Its metric leader progress takes one
    Newton step per call and up to three more when the leader moved over
    `formctl.kernels.CATCH_UP` since the last (`formctl.kernels.place_robots`; on an arc of
    radius R an error e of the projection becomes about e³/6R² a step), so the errors of a
    tick shown after many unshown ones match the recorded ones closely, not to the bit."""

    def __init__(self, rec: Recorder):
        if rec.block != 1 or rec.keep:
            raise ValueError("TickRows needs a recorder of one-tick blocks without a time series")
        self.rec = rec

    def __call__(
        self, t: float, poses: Array, ref: References, out: ControlOutput, m: Array | None
    ) -> Array:
        """Tick t [s] (arguments as `Recorder.record`) as rows (B, N, C)."""
        self.rec.record(t, poses, ref, out, m)
        return np.moveaxis(self.rec.buf[_CSV, 0], 0, -1)
