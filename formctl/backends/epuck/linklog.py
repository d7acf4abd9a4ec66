"""The robot backend's log: per tick and robot, what was commanded and how each link fared.

It becomes ``link.csv`` of a drive's results folder (one row per tick and robot, columns
`LINK_COLUMNS`) and the link figures of ``summary.json`` (latency, per-link counters).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from formctl.backends.epuck.link import EpuckLink

if TYPE_CHECKING:
    from formctl.backends.epuck.backend import EpuckBackend

LINK_COLUMNS = (
    "tick",
    "t",
    "robot",
    "left",
    "right",
    "saturated",
    "braked",
    "latency_ms",
    "timeouts",
    "corrupt",
    "retries",
    "battery",
    "left_steps",
    "right_steps",
    "late_ms",
    "missed",
)
"""tick; t [s since reset]; robot index; commanded wheels [steps/s]; saturated; braked (stopped
for lost poses or an expired command); the link's reply latency [ms]; its cumulative timeouts,
corrupt replies and retries; battery (raw, -1: unknown); last step counters [steps]; how late the
tick's poses were read [ms]; missed deadlines so far."""


class LinkLog:
    """Rows of `LINK_COLUMNS`, appended once per tick for every robot."""

    def __init__(self) -> None:
        self.rows: list[tuple[Any, ...]] = []

    def record(
        self,
        tick: int,
        t: float,
        links: Sequence[EpuckLink],
        left: NDArray[np.int64],
        right: NDArray[np.int64],
        sat: NDArray[np.bool_],
        braked: bool,
        latency: Sequence[float],
        late: float,
        missed: int,
    ) -> None:
        """One row per link: t [s], left/right (N,) [steps/s], latency (N,) [s], late [s]."""
        for i, link in enumerate(links):
            s = link.stats
            last = link._last
            self.rows.append(
                (
                    tick,
                    t,
                    i,
                    int(left[i]),
                    int(right[i]),
                    bool(sat[i]),
                    braked,
                    latency[i] * 1e3,
                    s.timeouts,
                    s.corrupt,
                    s.retries,
                    s.battery,
                    last.left if last else 0,
                    last.right if last else 0,
                    max(late, 0.0) * 1e3,
                    missed,
                )
            )

    def table(self) -> dict[str, list[Any]]:
        """Column name → values, for link.csv."""
        cols = list(zip(*self.rows, strict=True)) if self.rows else [()] * len(LINK_COLUMNS)
        return {name: list(col) for name, col in zip(LINK_COLUMNS, cols, strict=True)}

    def latency_ms(self) -> NDArray[np.float64]:
        """The finite reply latencies of every row [ms]."""
        lat = np.asarray([r[7] for r in self.rows], float)
        return lat[np.isfinite(lat)]


def link_summaries(links: Sequence[EpuckLink]) -> list[dict[str, Any]]:
    """Per link for summary.json: port, firmware version, request and failure counters."""
    return [
        {
            "port": link.url,
            "version": link.version,
            "requests": link.stats.requests,
            "timeouts": link.stats.timeouts,
            "corrupt": link.stats.corrupt,
            "retries": link.stats.retries,
            "battery": link.stats.battery,
        }
        for link in links
    ]


def robots_summary(be: EpuckBackend) -> dict[str, Any]:
    """Figures of a drive for summary.json: ticks, deadlines, link and pose-source counts, and
    whether UDP poses had to be signed (``pose_key``)."""
    iv = np.asarray(be.intervals)
    lat = be.log.latency_ms()
    return {
        "backend": "robots",
        "model": be.cfg.model,
        "dry_run": be.cfg.dry_run,
        "rate_hz": 1.0 / be.dt,
        "ticks": be.tick,
        "missed_deadlines": be.missed,
        "tick_interval_mean_s": float(iv.mean()) if iv.size else None,
        "tick_interval_max_s": float(iv.max()) if iv.size else None,
        "commands_expired": be.expired,
        "stale_pose_stops": be.stale_stops,
        "pauses": be.pauses,
        "latency_ms_median": float(np.median(lat)) if lat.size else None,
        "latency_ms_max": float(lat.max()) if lat.size else None,
        "poses": be.cfg.poses,
        "pose_key": be.pose_key is not None,
        "pose_stats": be.source.stats.as_dict() if be.source else {},
        **(be.truth.summary() if be.truth is not None else {}),
        "links": link_summaries(be.links),
    }
