"""Live view: a Foxglove WebSocket server on 127.0.0.1 that shows the group as it moves.

`LiveView` publishes, per variant, the 3D scene of `formctl.results.export.scene` (bodies,
headings, prescribed positions, links) on ``/<v>/scene``, the path on ``/path`` and each robot's
error channels as plottable JSON on ``/<v>/robot<i>/signals`` — the topics of the MCAP export,
so a layout made on one works on the other. The port is guarded by `formctl.live_gate`: a web
page in the user's browser reads the view only from the Foxglove app's origin, this machine's,
or one the user names (``--live-origin``); any other gets ``403``. Calling the view is the
loop's only contact with it: the call returns at once when less than 1/``rate`` s has passed
since the last publication, and a publication only hands encoded messages to the SDK's server
thread, so the loop is never held up by a client (the core does not import foxglove; the
runner takes a plain callback).

`replay` drives a view from a finished run folder at real time (× ``speed``): the simulator
finishes a run in milliseconds, so `formctl run --live` shows it afterwards, paced.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from formctl.errors import RunError
from formctl.live_gate import OriginGate
from formctl.loop.recorder import COLUMNS
from formctl.results.export import scene
from formctl.results.export.run_data import read_run
from formctl.trajectory import dense_points

Array = NDArray[Any]
HOST = "127.0.0.1"
RATE = 20.0  # publications per second, at most [Hz]
_PATH_EVERY = 1.0  # the path is re-sent for clients that join late [s]


class _Subscribed:
    """A foxglove ServerListener that notes the first subscription."""

    def __init__(self) -> None:
        self.event = threading.Event()

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.event.set()


class LiveView:
    """The server and its channels for ``variants`` of ``robots`` robots on ``path_xy`` (P, 2),
    on ``port`` (0: a free one) behind an `OriginGate`: web pages of other origins than the
    Foxglove app, this machine's or ``origins`` cannot read it."""

    def __init__(
        self,
        variants: list[str],
        robots: int,
        path_xy: Array,
        port: int = 8765,
        rate: float = RATE,
        origins: Sequence[str] = (),
    ):
        import foxglove
        from foxglove.channels import SceneUpdateChannel

        self.variants, self.robots, self.rate = variants, robots, rate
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
        self._path = scene.path_scene(path_xy)
        self._path_ch = SceneUpdateChannel("/path", context=self.context)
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

    def __call__(self, t: float, values: Array) -> bool:
        """Offer tick t [s] with values (B, N, C) in `COLUMNS` order; published when due
        (returns True), dropped otherwise. Never blocks on a client."""
        now = time.monotonic()
        if now - self._last < 1.0 / self.rate:
            return False
        self._last = now
        ns = scene.nanoseconds(t)
        if now - self._last_path >= _PATH_EVERY:
            self._path_ch.log(self._path, log_time=ns)
            self._last_path = now
        ix = [COLUMNS.index(c) for c in ("x", "y", "psi")]
        ir = [COLUMNS.index(c) for c in ("x_ref", "y_ref")]
        for b, v in enumerate(self.variants):
            row = values[b]
            self._scene[v].log(scene.tick_scene(v, t, row[:, ix], row[:, ir]), log_time=ns)
            for i in range(self.robots):
                self._signals[(v, i)].log(scene.signals(t, row[i], COLUMNS), log_time=ns)
        self.published += 1
        return True

    def close(self) -> None:
        self.gate.close()
        self.server.stop()


def replay(
    run_dir: str | Path,
    port: int = 8765,
    speed: float = 1.0,
    wait: float = 30.0,
    on_ready: Callable[[LiveView], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    origins: Sequence[str] = (),
) -> int:
    """Serve a run folder live: start the view, call ``on_ready`` (to print its URL), wait up to
    ``wait`` s for a client, then play the ticks at ``speed`` × real time. Returns the number of
    publications. Variants are played together on their common clock."""
    data = read_run(run_dir)
    names = [v.name for v in data.variants]
    path = dense_points(data.scenario.trajectory)[::10]
    view = LiveView(names, data.robots, path, port, origins=origins)
    try:
        if on_ready is not None:
            on_ready(view)
        view.wait_for_client(wait)
        T = max(len(v.t) for v in data.variants)
        dt = data.scenario.time.dt
        start = time.monotonic()
        for k in range(T):
            if should_stop is not None and should_stop():
                break
            lag = k * dt / speed - (time.monotonic() - start)
            if lag > 0:
                time.sleep(lag)
            vals = np.stack([v.values[min(k, len(v.t) - 1)] for v in data.variants])
            view(k * dt, vals)
        return view.published
    finally:
        view.close()
