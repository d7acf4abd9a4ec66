"""The tracker's self-check of its floor frame: how well the anchors fit, judged at the start
and on every frame.

At the first floor fix, a fit whose anchors' reprojection RMS exceeds the scenario's
``tracking.max_anchor_px`` refuses the run (`InputError`, one line naming each anchor's error):
a floor frame that does not fit its own anchors puts every pose off by about its floor error,
silently. Mid-run (a camera knocked, an anchor covered or moved) the poses of a fit above the
limit are sent marked ``degraded``, and the tracker says so once per episode, and again when the
fit recovers.

What it cannot see: whatever the fit absorbs. Four anchors at the corners of the image all sit
at about the same distance from the image centre, so a missing or wrong radial lens distortion
moves them alike and the camera pose absorbs it (0.47 px instead of 0.15 px with k1 = −0.12
left out, while robots in the middle are ~10 mm off); anchors also at the middle of the long
edges show it (2.1 px). See docs/how-to/tracking.md, "How well the floor frame fits".
"""

from __future__ import annotations

import numpy as np

from formctl.errors import InputError
from formctl.tracking.floor import Anchors, FloorFix

SAME_RADIUS = 0.25
"""Spread of the anchors' distances from the image centre (fraction of the largest) below
which they count as all at one distance: a radial lens error then moves them alike."""


def radial_spread(fix: FloorFix, anchors: Anchors, width: int, height: int) -> float:
    """(largest − smallest) / largest distance of the anchors' centres from the image centre
    in a ``width`` × ``height`` [px] frame, as the fit ``fix`` images them."""
    c = anchors.centre
    px = fix.to_image(np.column_stack([c, np.zeros(len(c))]))
    r = np.hypot(px[:, 0] - (width - 1) / 2, px[:, 1] - (height - 1) / 2)
    return float((r.max() - r.min()) / max(r.max(), 1e-9))


ONE_RADIUS = (
    "the anchors all lie at about the same distance from the image centre: a wrong lens model "
    "cannot show in the fit (add anchors at the middle of the long edges)"
)


class FloorWatch:
    """Judges each new `FloorFix` against ``limit_px`` [px]; ``degraded`` while it is above."""

    def __init__(self, limit_px: float) -> None:
        self.limit_px = limit_px
        self.started = False
        self.degraded = False

    def check(self, fix: FloorFix, frame: int, spread: float | None = None) -> list[str]:
        """The notes (one line each) that ``fix``, fitted in frame ``frame``, calls for; raises
        `InputError` when it is the first fix and above the limit. ``spread``: the anchors'
        `radial_spread` (said at the start when below `SAME_RADIUS`)."""
        bad = fix.judge(self.limit_px)
        mode = "camera pose" if fix.homography is None else "floor homography, no calibration"
        if not self.started:
            if bad is not None:
                raise InputError(
                    f"frame {frame}: {bad}: check the calibration, the anchors' positions and "
                    "yaw (docs/how-to/tracking.md)"
                )
            self.started = True
            return [
                f"floor frame ({mode}) from {fix.anchors_seen} anchors: reprojection RMS "
                f"{fix.rms_px:.2f} px, floor error {fix.floor_mm:.2f} mm "
                f"(limit {self.limit_px:g} px)",
                *([ONE_RADIUS] if spread is not None and spread < SAME_RADIUS else []),
            ]
        if bad is not None and not self.degraded:
            self.degraded = True
            return [f"frame {frame}: {bad}; poses are marked degraded until it fits again"]
        if bad is None and self.degraded:
            self.degraded = False
            return [
                f"frame {frame}: the floor frame fits again ({fix.rms_px:.2f} px, "
                f"{fix.floor_mm:.2f} mm)"
            ]
        return []
