"""Animation of a run: the robots moving, baseline and adaptive side by side, as video frames.

Each panel (one per variant) follows the group: the prescribed path, each robot as an oriented
e-puck-sized disc (`BODY_RADIUS`) with a trail of the last `TRAIL` seconds, its prescribed
position (×), the formation links, the time stamp and the live formation error (the worst
follower's distance from its prescribed position, in m and in % of the spacing). Frame j shows
the tick nearest to t = j·speed/fps; a variant that diverged stays on its last tick, marked.

`frames` yields (H, W, 3) uint8 arrays; `write_mp4` encodes them with imageio-ffmpeg's bundled
ffmpeg (H.264, yuv420p), `write_gif` with Pillow. Same run, same options → same frames.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator
from numpy.typing import NDArray

from formctl.figures import palette
from formctl.results.export.run_data import RunData, VariantSeries
from formctl.trajectory import dense_points

Array = NDArray[Any]
BODY_RADIUS = 0.037  # e-puck2 [m]
TRAIL = 3.0  # [s]
_TITLES = palette.VARIANT_TITLES


def frame_ticks(data: RunData, fps: float, speed: float) -> Array:
    """(F,) tick index of every frame on the scenario clock (frame j at t = j·speed/fps)."""
    dt = data.scenario.time.dt
    end = max(float(v.t[-1]) for v in data.variants if len(v.t))
    n = int(np.floor(end * fps / speed + 1e-9)) + 1
    return np.rint(np.arange(n) * speed / fps / dt).astype(np.int64)


class _Panel:
    """The artists of one variant's panel, updated in place frame by frame."""

    def __init__(self, ax: Any, v: VariantSeries, path: Array, view: float, spacing: float):
        self.ax, self.v, self.view, self.spacing = ax, v, view, spacing
        self.xy = np.stack([v.channel("x"), v.channel("y")], axis=-1)  # (T, N, 2)
        self.ref = np.stack([v.channel("x_ref"), v.channel("y_ref")], axis=-1)
        self.psi = v.channel("psi")
        self.err = v.channel("formation_error")
        n = v.robots
        ax.plot(path[:, 0], path[:, 1], color="0.6", lw=2.5, alpha=0.5, zorder=1)
        self.trails = [
            ax.plot([], [], color=palette.series(i), lw=1, zorder=2)[0] for i in range(n)
        ]
        self.links = ax.plot([], [], color="0.25", lw=1, ls=":", zorder=3)[0]
        self.refs = ax.plot([], [], "x", color="k", ms=6, mew=1.2, zorder=4)[0]
        self.bodies = [
            ax.add_patch(
                Circle((0, 0), BODY_RADIUS, fc=palette.series(i), ec="k", lw=0.6, alpha=0.85)
            )
            for i in range(n)
        ]
        self.heads = [ax.plot([], [], color="k", lw=1.2, zorder=6)[0] for _ in range(n)]
        box = {"fc": "white", "ec": "0.7", "alpha": 0.85}
        self.text = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top", fontsize=9,
                            family="monospace", bbox=box)  # fmt: skip
        ax.set_title(_TITLES.get(v.name, v.name), fontsize=10)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("$x$ [m]")
        ax.set_ylabel("$y$ [m]")
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.yaxis.set_major_locator(MaxNLocator(3))

    def show(self, k: int, dt: float) -> None:
        T = len(self.v.t)
        k_here = min(k, T - 1)
        t = float(self.v.t[k_here])
        p = self.xy[k_here]
        lo = max(0, k_here - int(TRAIL / dt))
        for i, line in enumerate(self.trails):
            line.set_data(self.xy[lo : k_here + 1, i, 0], self.xy[lo : k_here + 1, i, 1])
        self.links.set_data(
            np.column_stack([p[:-1, 0], p[1:, 0], np.full(len(p) - 1, np.nan)]).ravel(),
            np.column_stack([p[:-1, 1], p[1:, 1], np.full(len(p) - 1, np.nan)]).ravel(),
        )
        self.refs.set_data(self.ref[k_here, :, 0], self.ref[k_here, :, 1])
        for i, (body, head) in enumerate(zip(self.bodies, self.heads, strict=True)):
            body.center = (p[i, 0], p[i, 1])
            c, s = np.cos(self.psi[k_here, i]), np.sin(self.psi[k_here, i])
            head.set_data([p[i, 0], p[i, 0] + 1.4 * BODY_RADIUS * c],
                          [p[i, 1], p[i, 1] + 1.4 * BODY_RADIUS * s])  # fmt: skip
        e = self.err[k_here, 1:] if self.v.robots > 1 else self.err[k_here]
        e_max = float(np.nanmax(e)) if np.isfinite(e).any() else float("nan")
        state = "  DIVERGED" if k >= T else ""
        self.text.set_text(
            f"t = {t:6.2f} s{state}\ne = {e_max:.4f} m ({100 * e_max / self.spacing:.1f} %)"
        )
        centre = p.mean(axis=0)
        self.ax.set_xlim(centre[0] - self.view, centre[0] + self.view)
        self.ax.set_ylim(centre[1] - 0.8 * self.view, centre[1] + 0.8 * self.view)


def frames(
    data: RunData, fps: float = 20.0, speed: float = 1.0, width: int = 960
) -> Iterator[Array]:
    """The video frames (H, W, 3) uint8 of the run; W = width, H = width·9/16, both rounded to
    16 (H.264 macro blocks). speed: simulated seconds per second of video."""
    width = max(16, int(width) // 16 * 16)
    height = max(16, int(round(width * 9 / 16)) // 16 * 16)
    dpi = 100.0
    order = palette.in_order(v.name for v in data.variants)  # as the figures: baseline first
    variants = [v for n in order for v in data.variants if v.name == n]
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(variants), squeeze=False)[0]
    spacing = data.scenario.formation.spacing
    n = data.robots
    view = max(0.4, 1.2 * spacing * max(n - 1, 1))  # half-width of the followed window [m]
    path = dense_points(data.scenario.trajectory)[::10]
    panels = [_Panel(ax, v, path, view, spacing) for ax, v in zip(axes, variants, strict=True)]
    fig.suptitle(f"{data.scenario.name} — × prescribed positions, ⋯ formation links", fontsize=10)
    dt = data.scenario.time.dt
    for j, k in enumerate(frame_ticks(data, fps, speed)):
        for panel in panels:
            panel.show(int(k), dt)
        canvas.draw()
        if j == 0:  # the layout of the first frame holds for all: no solver per frame
            fig.set_layout_engine("none")
        yield np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def write_mp4(frame_iter: Iterator[Array], path: Path, fps: float) -> int:
    """Encode frames as H.264 MP4 at ``path`` with the bundled ffmpeg; returns the frame count."""
    import imageio_ffmpeg

    first = next(frame_iter)
    h, w = first.shape[:2]
    writer = imageio_ffmpeg.write_frames(
        str(path), (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p", quality=7,
        macro_block_size=16, ffmpeg_log_level="error",
        output_params=["-threads", "1", "-fflags", "+bitexact", "-flags:v", "+bitexact"],
    )  # fmt: skip
    writer.send(None)
    writer.send(first)
    count = 1
    for frame in frame_iter:
        writer.send(frame)
        count += 1
    writer.close()
    return count


def write_gif(frame_iter: Iterator[Array], f: IO[bytes], fps: float) -> int:
    """Encode frames as a looping GIF with Pillow; returns the frame count."""
    from PIL import Image

    images = [Image.fromarray(a).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
              for a in frame_iter]  # fmt: skip
    if not images:
        return 0
    images[0].save(f, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(round(1000 / fps)), loop=0, optimize=False)  # fmt: skip
    return len(images)
