"""The tracker loop: frames → marker poses (`formctl.tracking.tracker`) → datagrams and
``track.csv`` (`formctl.tracking.outputs`), at a rate and a pace."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from formctl.tracking.frames import Frame
from formctl.tracking.outputs import TrackLog, datagram
from formctl.tracking.tracker import TrackedFrame, Tracker


@dataclass
class TrackStats:
    """What a run of the loop did: frames read and processed, poses sent (measured, and
    predicted through a missed detection), latency per frame with poses [s], frames per problem
    kind (`TrackedFrame.kind`), frames whose poses were marked degraded."""

    frames: int = 0
    processed: int = 0
    poses: int = 0
    predicted: int = 0
    degraded: int = 0
    latency: list[float] = field(default_factory=list)
    problems: dict[str, int] = field(default_factory=dict)


def run_tracker(
    frames: Iterable[Frame],
    tracker: Tracker,
    send: Callable[[bytes], None] | None,
    log: TrackLog | None,
    *,
    rate: float | None = None,
    pace: float | None = None,
    stop: Callable[[], object] | None = None,
    on_frame: Callable[[TrackedFrame], None] | None = None,
    duration: float | None = None,
) -> TrackStats:
    """Track every frame (at most ``rate`` per second of stream time) until ``duration`` [s]
    of stream time; ``pace``: play a recorded stream at this many frames per second of wall
    time (None: as fast as it decodes), each frame captured at its scheduled time (start +
    index / pace: ``t`` and the latency count from it)."""
    stats = TrackStats()
    next_t = -np.inf
    start, start_t = time.monotonic(), time.time()
    for frame in frames:
        if duration is not None and frame.stream_t >= duration - 1e-9:
            break
        stats.frames += 1
        if stop is not None and stop():
            break
        if pace:
            due = frame.index / pace
            wait = start + due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            frame.mono, frame.t = start + due, start_t + due
        if rate is not None:
            if frame.stream_t < next_t - 1e-6:
                continue
            next_t = max(next_t, frame.stream_t) + 1.0 / rate
        tf = tracker.process(frame)
        stats.processed += 1
        if tf.kind is not None:
            stats.problems[tf.kind] = stats.problems.get(tf.kind, 0) + 1
        data = datagram(tf)
        if data is not None and send is not None:
            send(data)
        latency = time.monotonic() - frame.mono
        if len(tf.robots.ids):
            n_pred = int(tf.robots.predicted.sum())
            stats.poses += len(tf.robots.ids) - n_pred
            stats.predicted += n_pred
            stats.degraded += tf.degraded
            stats.latency.append(latency)
        if log is not None:
            log.write(tf, latency)
        if on_frame is not None:
            on_frame(tf)
    return stats
