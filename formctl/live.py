"""Live view: a Foxglove WebSocket server on 127.0.0.1 that shows the group as it moves.

`LiveView` publishes, per variant, the 3D scene of `formctl.results.export.scene` (bodies,
headings, prescribed positions, links) on ``/<v>/scene``, the robots' frames on ``/tf``, the
path on ``/path`` and each robot's error channels as plottable JSON on
``/<v>/robot<i>/signals`` — the topics of the MCAP export, stamped as it is (the run's start
``start_ns`` + t, Unix time), so a layout made on one works on the other. The port is guarded
by `formctl.live_gate`: a web page in the user's browser reads the view only from the Foxglove
app's origin, this machine's, or one the user names (``--live-origin``); any other gets
``403``. Calling the view is the loop's only contact with it: the call returns at once when
less than 1/``rate`` s has passed since the last publication, and a publication only hands
encoded messages to the SDK's server thread (which keeps at most its backlog per client and
drops the oldest), so the loop is never held up by a client (the core does not import
foxglove; the runner takes a plain callback).

`feed` makes the loop's per-tick observer (`formctl.loop.runner.run_loop`) of a view: each tick
becomes rows of timeseries.csv (`formctl.loop.recorder.TickRows`) offered to the view, and, for
a simulation, the tick waits for the wall clock (`Pace`: real time × ``speed``), so `formctl run
--live` shows the run while it is simulated; a drive runs in real time already.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from formctl.controller import ControlOutput
from formctl.errors import RunError
from formctl.live_gate import OriginGate
from formctl.loop.batch import Batch, TickObserver, tick_rows
from formctl.loop.recorder import COLUMNS
from formctl.planning import References
from formctl.results.export import scene

Array = NDArray[Any]
HOST = "127.0.0.1"
RATE = 20.0  # publications per second, at most [Hz]
_PATH_EVERY = 1.0  # the path is re-sent for clients that join late [s]


class _Subscribed:
    """A foxglove ServerListener that notes the first subscription (and takes the end of one,
    which the SDK reports too)."""

    def __init__(self) -> None:
        self.event = threading.Event()

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.event.set()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        pass


class LiveView:
    """The server and its channels for ``variants`` of ``robots`` robots on ``path_xy`` (P, 2),
    on ``port`` (0: a free one) behind an `OriginGate`: web pages of other origins than the
    Foxglove app, this machine's or ``origins`` cannot read it. ``start_ns``: the Unix time
    [ns] of t = 0 (`scene.start_ns`), which a feed may set before the first tick."""

    def __init__(
        self,
        variants: list[str],
        robots: int,
        path_xy: Array,
        port: int = 8765,
        rate: float = RATE,
        origins: Sequence[str] = (),
        start_ns: int = 0,
    ):
        import foxglove
        from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

        self.variants, self.robots, self.rate = variants, robots, rate
        self.start_ns = start_ns
        self.context = foxglove.Context()
        self.listener = _Subscribed()
        self.server = foxglove.start_server(
            name="formctl", host=HOST, port=0, context=self.context,
            server_listener=cast(Any, self.listener),
        )  # fmt: skip
        try:
            self.gate = OriginGate(HOST, port, self.server.port, origins)
        except OSError as exc:
            self.server.stop()
            raise RunError(f"live view: cannot listen on {HOST}:{port}: {exc.strerror}") from None
        self._path_xy = path_xy
        self._path_ch = SceneUpdateChannel("/path", context=self.context)
        self._tf = FrameTransformsChannel("/tf", context=self.context)
        self._scene = {v: SceneUpdateChannel(f"/{v}/scene", context=self.context) for v in variants}
        schema = scene.signals_schema()
        self._signals = {
            (v, i): foxglove.Channel(f"/{v}/robot{i}/signals", schema=schema, context=self.context)
            for v in variants
            for i in range(robots)
        }
        self._last = -np.inf
        self._last_path = -np.inf
        self.published = 0

    @property
    def url(self) -> str:
        return f"ws://{HOST}:{self.gate.port}"

    def wait_for_client(self, timeout: float) -> bool:
        """Block until a client subscribes to a channel (True) or ``timeout`` s pass."""
        return self.listener.event.wait(timeout)

    def due(self) -> bool:
        """Whether a tick offered now would be published (1/``rate`` s since the last)."""
        return time.monotonic() - self._last >= 1.0 / self.rate

    def __call__(self, t: float, values: Array) -> bool:
        """Offer tick t [s] with values (B, N, C) in `COLUMNS` order; published when due
        (returns True), dropped otherwise. Never blocks on a client."""
        now = time.monotonic()
        if now - self._last < 1.0 / self.rate:
            return False
        self._last = now
        ns = self.start_ns + scene.nanoseconds(t)
        if now - self._last_path >= _PATH_EVERY:
            self._path_ch.log(scene.path_scene(self._path_xy, ns), log_time=ns)
            self._last_path = now
        ix = [COLUMNS.index(c) for c in ("x", "y", "psi")]
        ir = [COLUMNS.index(c) for c in ("x_ref", "y_ref")]
        for b, v in enumerate(self.variants):
            row = values[b]
            poses = row[:, ix]
            self._tf.log(scene.frame_transforms(v, ns, poses), log_time=ns)
            self._scene[v].log(scene.tick_scene(v, ns, poses, row[:, ir]), log_time=ns)
            for i in range(self.robots):
                self._signals[(v, i)].log(scene.signals(t, row[i], COLUMNS), log_time=ns)
        self.published += 1
        return True

    def close(self) -> None:
        self.gate.close()
        self.server.stop()


class Pace:
    """Holds a simulated loop to the wall clock: `wait` (t) returns once t / ``speed`` seconds
    have passed since its first call (``speed`` inf: at once, as fast as the loop runs)."""

    def __init__(self, speed: float = 1.0):
        if not speed > 0:
            raise ValueError(f"speed {speed}: expected > 0")
        self.speed = speed
        self._start: float | None = None

    def wait(self, t: float) -> None:
        now = time.monotonic()
        if self._start is None:
            self._start = now - t / self.speed
        lag = self._start + t / self.speed - now
        if lag > 0:
            time.sleep(lag)


def feed(view: LiveView, batch: Batch, epoch: float, pace: Pace | None = None) -> TickObserver:
    """The per-tick observer (`formctl.loop.runner.run_loop` ``on_tick``) that shows ``batch``
    on ``view``: stamps from ``epoch``, the Unix time [s] of the run's t = 0; with ``pace``,
    each tick first waits for the wall clock (a simulation; a drive is paced by its robots).
    A tick the view would drop costs a clock reading; one it shows, its rows
    (`formctl.loop.recorder.TickRows`, ~0.2 ms) and the publication (~1.2 ms for 3 robots with
    a client subscribed)."""
    view.start_ns = scene.start_ns(epoch)
    rows = tick_rows(batch)

    def observe(
        t: float, poses: Array, ref: References, out: ControlOutput, m: Array | None
    ) -> None:
        if pace is not None:
            pace.wait(t)
        if view.due():
            view(t, rows(t, poses, ref, out, m))

    return observe
