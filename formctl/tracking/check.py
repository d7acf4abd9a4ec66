"""`formctl track check`: the set-up, judged before a run — what the camera sees, which anchors
and robots it finds, how well the floor frame fits, and what to fix.

It looks at up to ``frames`` frames of the source, keeps the frame that shows the most anchors,
and reports on it (with each marker's detection rate over all the frames looked at):

* the frame size against the calibration, and the mode (camera pose, or floor homography);
* each anchor: seen or not, its own reprojection error in the fit; the fit's RMS and floor error
  against ``tracking.max_anchor_px``; whether the anchors lie at two distances from the image
  centre (else a wrong lens model cannot show);
* each robot: seen or not, its pose and fit, its marker's size in pixels;
* marker ids in view that the scenario does not know, and ids seen twice.

`SetupCheck.fixes` lists what to change, one line each; none means ready. `annotate` draws the
frame with every marker found (anchors green, robots blue, unknown ids red).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from formctl.tracking.floor import MIN_ANCHORS, FloorFix, locate_floor, robot_poses
from formctl.tracking.frames import Frame
from formctl.tracking.markers import Detections, MarkerDetector
from formctl.tracking.selfcheck import ONE_RADIUS, SAME_RADIUS, radial_spread
from formctl.tracking.tracker import MAX_REPROJ_PX, TrackerSetup

SMALL_PX = 15.0
"""Marker side in the image below which decoding starts to fail [px] (docs/how-to/tracking.md)."""


@dataclass
class SetupCheck:
    """What `check_setup` found: ``lines`` to show (one fact each), ``fixes`` to make (one
    action each; none: ready), the frame judged and its detections."""

    lines: list[str] = field(default_factory=list)
    fixes: list[str] = field(default_factory=list)
    gray: NDArray[np.uint8] | None = None
    detections: Detections | None = None
    floor: FloorFix | None = None

    @property
    def ready(self) -> bool:
        return not self.fixes


def _side_px(corners: NDArray) -> float:
    return float(np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=-1).mean())


def check_setup(frames: Iterable[Frame], setup: TrackerSetup, count: int = 10) -> SetupCheck:
    """Judge ``setup`` on up to ``count`` frames of ``frames``."""
    out = SetupCheck()
    detector = MarkerDetector(setup.dictionary)
    anchors = setup.anchors
    known = set(anchors.ids) | set(setup.robot_ids)
    seen: dict[int, int] = {}
    looked = 0
    best: tuple[int, Frame, Detections] | None = None
    for frame in frames:
        if looked >= count:
            break
        if frame.gray is None:
            continue
        looked += 1
        det = detector.detect(frame.gray)
        for i in set(det.ids.tolist()):
            seen[i] = seen.get(i, 0) + 1
        n = len(set(det.ids.tolist()) & set(anchors.ids))
        if best is None or n > best[0]:
            best = (n, frame, det)
    if best is None:
        out.fixes.append("no readable frame from the source")
        return out
    _, frame, det = best
    assert frame.gray is not None
    out.gray, out.detections = frame.gray, det
    h, w = frame.gray.shape
    cal = setup.calibration
    mode = "floor homography (no calibration)" if cal is None else "camera pose (calibrated)"
    out.lines.append(f"frames: {looked} looked at, {w}x{h}; floor frame by {mode}")
    if cal is not None and (w, h) != tuple(cal.image_size):
        cw, ch = cal.image_size
        out.fixes.append(
            f"frames are {w}x{h}, the calibration is for {cw}x{ch}: calibrate at {w}x{h}"
        )
        return out
    fix = locate_floor(det, anchors, cal, setup.camera_position)
    out.floor = fix
    for k, i in enumerate(anchors.ids):
        x, y = anchors.centre[k]
        where = f"anchor {i} at ({x:g}, {y:g})"
        if i not in seen:
            out.lines.append(f"{where}: not seen")
            out.fixes.append(
                f"{where} is not seen: is it in view, flat, lit, with its white border?"
            )
            continue
        err = f", {fix.anchor_px[i]:.2f} px off the fit" if fix and i in fix.anchor_px else ""
        out.lines.append(f"{where}: seen in {seen[i]}/{looked} frames{err}")
    if fix is None:
        out.fixes.append(
            f"fewer than {MIN_ANCHORS} anchors in one frame: no floor frame (see the anchors above)"
        )
    else:
        out.lines.append(
            f"floor fit: reprojection RMS {fix.rms_px:.2f} px, floor error {fix.floor_mm:.2f} mm "
            f"(limit tracking.max_anchor_px {setup.max_anchor_px:g} px)"
        )
        if fix.rms_px > setup.max_anchor_px:
            worst, e = max(fix.anchor_px.items(), key=lambda kv: kv[1])
            others = [v for i, v in fix.anchor_px.items() if i != worst]
            if others and e > 2 * max(others):
                out.fixes.append(
                    f"anchor {worst} fits {e:.2f} px off, the others ≤ {max(others):.2f} px: "
                    "check its measured position and its yaw (counter-clockwise degrees, 0: "
                    "top edge toward +y)"
                )
            else:
                out.fixes.append(
                    f"every anchor fits badly ({fix.rms_px:.2f} px RMS): "
                    + (
                        "check the calibration (lens distortion, resolution)"
                        if cal is not None
                        else "the lens distorts or the anchors' positions are off: calibrate "
                        "(`formctl track calibrate`) or re-measure them"
                    )
                )
        if radial_spread(fix, anchors, w, h) < SAME_RADIUS:
            out.lines.append(ONE_RADIUS)
    robots = det.select(set(setup.robot_ids))
    found = dict(zip(robots.ids.tolist(), range(len(robots.ids)), strict=True))
    fixes = (
        robot_poses(robots, fix, cal, setup.marker_size, setup.marker_height)
        if fix is not None
        else None
    )
    for i in setup.robot_ids:
        if i not in found:
            out.lines.append(f"robot id {i}: not seen")
            out.fixes.append(f"robot id {i} is not seen: is its marker on, flat, in view?")
            continue
        side = _side_px(robots.corners[found[i]])
        text = f"robot id {i}: seen in {seen.get(i, 0)}/{looked} frames, marker {side:.0f} px"
        if fixes is not None and i in fixes.ids.tolist():
            j = fixes.ids.tolist().index(i)
            x, y, th = fixes.poses[j]
            e = fixes.reproj_px[j]
            text += f", at ({x:.3f}, {y:.3f}) m, θ {np.degrees(th):.0f}°, fit {e:.2f} px"
            if e > MAX_REPROJ_PX:
                out.fixes.append(
                    f"robot id {i}'s marker fits {e:.1f} px off a flat {setup.marker_size:g} m "
                    f"square at {setup.marker_height:g} m: check tracking.marker_size and "
                    "marker_height"
                )
        out.lines.append(text)
        if side < SMALL_PX:
            out.fixes.append(
                f"robot id {i}'s marker is {side:.0f} px across (< {SMALL_PX:g}): larger "
                "markers, a lower camera or a higher resolution"
            )
    unknown = sorted(set(det.ids.tolist()) - known)
    if unknown:
        out.lines.append(f"ids in view the scenario does not know: {unknown}")
        out.fixes.append(
            f"marker ids {unknown} are in view but neither a robot's tracker_id nor an anchor"
        )
    twice = [i for i in det.repeated() if i in known]
    if twice:
        out.fixes.append(f"ids {twice} are seen twice: each marker id once in the arena")
    return out


def annotate(check: SetupCheck, setup: TrackerSetup) -> NDArray[np.uint8]:
    """The judged frame in colour, each marker outlined with its id: anchors green, robots
    blue, ids the scenario does not know red."""
    assert check.gray is not None and check.detections is not None
    img = cv2.cvtColor(check.gray, cv2.COLOR_GRAY2BGR)
    det = check.detections
    for i, c in zip(det.ids.tolist(), det.corners, strict=True):
        colour = (
            (0, 170, 0)
            if i in setup.anchors.ids
            else (200, 90, 0)
            if i in setup.robot_ids
            else (0, 0, 220)
        )
        pts = np.round(c * 16).astype(np.int32)
        cv2.polylines(img, [pts], True, colour, 2, cv2.LINE_AA, shift=4)
        x, y = c.min(0)
        cv2.putText(img, str(i), (int(x), int(y) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1)
    return np.asarray(img, np.uint8)
