"""The tracker: a frame → the robots' marker poses on the floor (`Tracker.process`).

A robot not seen in a frame is absent from it (drive's staleness rule then stops the robots if
it stays unseen), and so is one whose fit is off (`MAX_REPROJ_PX`) or whose id is seen twice.
The floor frame (camera pose, or floor homography without a calibration) is re-fitted on every
frame that shows ≥ 4 anchors and kept otherwise. Where its poses go is `formctl.tracking.outputs`;
the loop over frames is `formctl.tracking.run`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formctl.errors import InputError
from formctl.scenario import Scenario
from formctl.tracking.camera import Calibration, read_calibration
from formctl.tracking.filter import PoseFilter
from formctl.tracking.floor import (
    MIN_ANCHORS,
    Anchors,
    FloorFix,
    RobotFixes,
    locate_floor,
    robot_poses,
)
from formctl.tracking.frames import Frame
from formctl.tracking.markers import MarkerDetector, dictionary_size
from formctl.tracking.selfcheck import FloorWatch, radial_spread

MAX_REPROJ_PX = 1.5


@dataclass
class TrackerSetup:
    """Everything the tracker needs: intrinsics (None: the floor homography, markers at
    height 0), anchors, robot marker ids, size and height [m], the anchors' reprojection RMS
    limit [px]."""

    calibration: Calibration | None
    anchors: Anchors
    robot_ids: list[int]
    marker_size: float
    marker_height: float
    dictionary: str
    rate: float | None = None
    max_anchor_px: float = 1.0
    predict_frames: int = 3
    camera_position: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        """`InputError` for geometry the floor homography cannot map."""
        h = self.marker_height
        if self.calibration is None and h and self.camera_position is None:
            raise InputError(
                f"tracking.marker_height {h:g}: markers above the floor need a "
                "calibration (--calibration FILE or tracking.calibration, from `formctl track "
                "calibrate`) or, for the floor homography, tracking.camera_position: the "
                "camera's optical centre [x, y, z] m, measured"
            )
        if self.calibration is None and self.camera_position is not None:
            z = self.camera_position[2]
            if not z > 2 * h:
                raise InputError(
                    f"tracking.camera_position: height {z:g} m, expected the camera above the "
                    "floor and well above the markers"
                )

    @classmethod
    def from_scenario(cls, s: Scenario, calibration: str | None = None) -> TrackerSetup:
        """From the scenario's ``tracking:`` section and robots; ``calibration`` overrides the
        file named there. `InputError` for what cannot work (too few anchors, clashing ids)."""
        tr = s.tracking
        if len(tr.anchors) < MIN_ANCHORS:
            raise InputError(
                f"tracking.anchors: {len(tr.anchors)} anchors, need at least {MIN_ANCHORS} at "
                "measured floor positions, e.g. [{id: 46, position: [0, 0]}, …]"
            )
        robot_ids = [
            i if s.robot(i).tracker_id is None else int(s.robot(i).tracker_id or 0)
            for i in range(s.formation.robots)
        ]
        anchor_ids = [a.id for a in tr.anchors]
        clash = sorted(set(robot_ids) & set(anchor_ids))
        if clash:
            raise InputError(f"tracking: marker ids {clash} are both a robot's and an anchor's")
        if len(set(robot_ids)) != len(robot_ids):
            raise InputError(f"robots: tracker ids must be distinct, got {robot_ids}")
        size = dictionary_size(tr.dictionary)
        beyond = [i for i in robot_ids + anchor_ids if not 0 <= i < size]
        if beyond:
            raise InputError(f"tracking: ids {beyond} are not in {tr.dictionary} (0-{size - 1})")
        path = calibration or tr.calibration
        if path is not None and tr.marker_height is None:
            raise InputError(
                "tracking.marker_height: required with a calibration, the height of the robot "
                "markers above the floor [m] (an e-puck2's top ~0.05; 0 for markers on the floor)"
            )
        return cls(
            read_calibration(path) if path is not None else None,
            Anchors.from_config(tr.anchors, tr.anchor_size or tr.marker_size),
            robot_ids,
            tr.marker_size,
            tr.marker_height or 0.0,
            tr.dictionary,
            tr.rate,
            tr.max_anchor_px,
            tr.predict_frames,
            tr.camera_position,
        )


@dataclass
class TrackedFrame:
    """One processed frame: its `Frame`, the robots found, the floor fix used, a problem (one
    line) and its kind: corrupt | no-floor | no-robot | repeated | rejected; degraded: the
    floor fix is above ``max_anchor_px``; notes: what the self-check says once (one line each)."""

    frame: Frame
    robots: RobotFixes
    floor: FloorFix | None
    problem: str | None = None
    kind: str | None = None
    degraded: bool = False
    notes: list[str] = field(default_factory=list)


class Tracker:
    """Frame → `TrackedFrame` (stateful: keeps the last floor fix)."""

    def __init__(self, setup: TrackerSetup) -> None:
        self.setup = setup
        self.detector = MarkerDetector(setup.dictionary)
        self.floor: FloorFix | None = None
        self._robots = set(setup.robot_ids)
        self._checked = False
        self.watch = FloorWatch(setup.max_anchor_px)
        self.filter = (
            PoseFilter(setup.marker_size, setup.predict_frames) if setup.predict_frames else None
        )

    def process(self, frame: Frame) -> TrackedFrame:
        empty = RobotFixes(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0))
        if frame.gray is None:
            why = f"frame {frame.index}: corrupt, skipped ({frame.problem})"
            return TrackedFrame(frame, empty, self.floor, why, "corrupt")
        if not self._checked and self.setup.calibration is not None:
            h, w = frame.gray.shape
            self.setup.calibration.check_frame(w, h, f"frame {frame.index}")
        self._checked = True
        det = self.detector.detect(frame.gray)
        s = self.setup
        fix = locate_floor(det, s.anchors, s.calibration, s.camera_position)
        notes = []
        if fix is not None:
            h, w = frame.gray.shape
            spread = None if self.watch.started else radial_spread(fix, self.setup.anchors, w, h)
            notes = self.watch.check(fix, frame.index, spread)
            self.floor = fix
        if self.floor is None:
            seen = len(set(det.ids.tolist()) & set(self.setup.anchors.ids))
            return TrackedFrame(
                frame,
                empty,
                None,
                f"frame {frame.index}: no floor frame yet, "
                f"{seen} of the ≥ {MIN_ANCHORS} anchors needed are in view",
                "no-floor",
            )
        fixes = robot_poses(
            det.select(self._robots), self.floor, s.calibration, s.marker_size, s.marker_height
        )
        good = fixes.reproj_px <= MAX_REPROJ_PX
        problems = [f"id {i} seen twice, ignored" for i in det.repeated() if i in self._robots]
        kind = "repeated" if problems else None
        problems += [
            f"id {i} rejected, its corners are {e:.1f} px off a flat {s.marker_size * 100:g} cm "
            f"square at {s.marker_height * 100:g} cm"
            for i, e in zip(fixes.ids[~good].tolist(), fixes.reproj_px[~good], strict=True)
        ]
        kind = kind or ("rejected" if not good.all() else None)
        fixes = fixes.take(good)
        if not len(fixes.ids) and not problems:
            problems, kind = ["no robot marker seen"], "no-robot"
        if self.filter is not None:  # the robots missed lately, predicted
            fixes = self.filter.step(frame.stream_t, fixes)
        problem = f"frame {frame.index}: {'; '.join(problems)}" if problems else None
        return TrackedFrame(frame, fixes, self.floor, problem, kind, self.watch.degraded, notes)
