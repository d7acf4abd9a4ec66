"""The anchor ``yaw`` convention, drawn: anchors seen from above (the camera's view with the
world's +x to the right and +y up), each rotated by its yaw, counter-clockwise in degrees from
"top edge toward +y". The markers are placed by `formctl.tracking.floor.Anchors.from_config`,
the tracker's own reading of the scenario, so the figure shows what the tracker assumes.

``python -m formctl.figures.anchor_yaw docs/img/anchor-yaw.png`` writes docs/how-to/tracking.md's
figure.
"""

from __future__ import annotations

import sys

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Arc
from matplotlib.transforms import Affine2D

from formctl.figures import palette
from formctl.figures.palette import SERIES
from formctl.scenario import TrackingAnchor
from formctl.tracking.floor import Anchors
from formctl.tracking.markers import marker_bitmap, marker_cells

YAWS = (0.0, 90.0, -30.0)
"""The yaws drawn [deg]."""
DICTIONARY = "DICT_4X4_50"
SIDE = 0.08
"""Black square side of the drawn anchors [m]."""


def yaw_figure(yaws: tuple[float, ...] = YAWS, marker_id: int = 46) -> Figure:
    """One panel per yaw: the same anchor marker (``marker_id``) as printed, rotated as the
    tracker takes it, its top edge's direction and the yaw angle from +y."""
    fig = Figure(figsize=(3.2 * len(yaws), 3.6), dpi=100)
    anchors = Anchors.from_config(
        [TrackingAnchor(id=k, position=(0.0, 0.0), yaw=y) for k, y in enumerate(yaws)],
        SIDE,
    )
    cells = marker_cells(DICTIONARY)
    full = SIDE * (cells + 2) / cells  # with the one-cell quiet zone
    for k, yaw in enumerate(yaws):
        ax = fig.add_subplot(1, len(yaws), k + 1, facecolor=palette.FLOOR)
        h = full / 2
        image = ax.imshow(
            marker_bitmap(DICTIONARY, marker_id, 20),
            cmap="gray",
            vmin=0,
            vmax=255,
            extent=(-h, h, -h, h),
            interpolation="nearest",
            zorder=1,
        )
        up = float(anchors.up[k])  # the top edge's direction [rad from +x]
        image.set_transform(Affine2D().rotate(up - np.pi / 2) + ax.transData)
        r = 0.085
        axis = {"arrowstyle": "->", "color": palette.GUIDE, "lw": 1}
        ax.annotate("", (0, 0.1), (0, 0), arrowprops=axis, zorder=0.5)  # under the marker
        ax.annotate("", (0.1, 0), (0, 0), arrowprops=axis, zorder=0.5)
        ax.text(0.102, -0.004, "+x", color=palette.GUIDE, va="top", fontsize=9)
        ax.text(0.004, 0.102, "+y", color=palette.GUIDE, ha="left", fontsize=9)
        ax.annotate(
            "",
            (r * np.cos(up), r * np.sin(up)),
            (SIDE / 2 * np.cos(up), SIDE / 2 * np.sin(up)),  # from the top edge outward
            arrowprops={"arrowstyle": "-|>", "color": SERIES[0], "lw": 2},
        )
        lo, hi = sorted((90.0, 90.0 + yaw))
        if yaw:
            ax.add_patch(Arc((0, 0), 0.12, 0.12, theta1=lo, theta2=hi, color=SERIES[0], lw=1.2))
        ax.set_title(f"yaw: {yaw:g}", fontsize=10)
        ax.set_xlim(-0.115, 0.125)
        ax.set_ylim(-0.115, 0.125)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(
        f"anchor {marker_id} at yaw [deg], counter-clockwise seen from above; 0: its top edge "
        "faces +y (blue: the top edge's direction)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    yaw_figure().savefig(sys.argv[1] if len(sys.argv) > 1 else "anchor-yaw.png")
