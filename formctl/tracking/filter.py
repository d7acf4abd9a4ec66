"""Carrying a robot through a few missed detections: a constant-velocity Kalman filter per
robot on x, y and θ, each axis its own [position, velocity] filter.

Measured poses pass through unchanged (the filter only learns from them: smoothing them would
add lag that `formctl drive`'s differentiator already covers); a robot missing from a frame —
occluded, blurred, its id seen twice, its fit rejected — is predicted at that frame's time for
at most ``max_gap`` consecutive frames, flagged ``predicted``, with its uncertainty grown by the
prediction; after that it is absent, and drive's staleness rule stops the robots.

Noise model. Measurement: the pose's own ``sd`` (2-D RMS, so sd/√2 per axis) and, for θ, that
over half the marker's side (the lever the heading is measured on). Process: white
acceleration of spectral density ``a² τ``, with the e-puck's acceleration limits of
`formctl drive` (0.5 m/s², 10 rad/s²) held over τ = 0.2 s: a robot braking or turning at its
limit during a gap of three frames at 30 Hz (0.1 s) drifts ½ a t² ≈ 2.5 mm off the
prediction, within the predicted sd's growth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from formctl.tracking.floor import RobotFixes

Array = NDArray[np.float64]

ACCEL = np.array([0.5, 0.5, 10.0])
"""Acceleration scale per axis: x, y [m/s²], θ [rad/s²]."""
TAU = 0.2
"""Time over which an acceleration holds in the process noise [s]."""


@dataclass
class _Track:
    """One robot: state (3, 2) rows x, y, θ of [value, rate]; covariance (3, 2, 2); time of the
    state [s, stream]; frames missed in a row."""

    state: Array
    cov: Array
    t: float
    missed: int = 0


def _predict(tr: _Track, t: float) -> tuple[Array, Array]:
    """State and covariance of ``tr`` at time ``t`` [s]."""
    dt = max(t - tr.t, 0.0)
    f = np.array([[1.0, dt], [0.0, 1.0]])
    s = (ACCEL**2 * TAU)[:, None, None]
    q = s * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])[None]
    state = tr.state @ f.T
    cov = f[None] @ tr.cov @ f.T[None] + q
    return state, cov


@dataclass
class PoseFilter:
    """The filters of every robot seen; ``max_gap`` frames at most predicted in a row."""

    size: float
    max_gap: int = 3
    tracks: dict[int, _Track] = field(default_factory=dict)

    def step(self, t: float, fixes: RobotFixes) -> RobotFixes:
        """The frame at stream time ``t`` [s] measured ``fixes``: updates their filters and
        returns them followed by the predictions of robots missing (≤ ``max_gap`` frames)."""
        seen = set()
        for i, pose, sd in zip(fixes.ids.tolist(), fixes.poses, fixes.sd, strict=True):
            seen.add(i)
            self._update(i, t, pose, float(sd))
        ids, poses, sds = [], [], []
        for i, tr in list(self.tracks.items()):
            if i in seen:
                continue
            tr.missed += 1
            if tr.missed > self.max_gap:
                del self.tracks[i]
                continue
            state, cov = _predict(tr, t)
            ids.append(i)
            theta = (state[2, 0] + np.pi) % (2 * np.pi) - np.pi
            poses.append([state[0, 0], state[1, 0], theta])
            sds.append(float(np.sqrt(cov[0, 0, 0] + cov[1, 0, 0])))
        if not ids:
            return fixes
        k = len(ids)
        return RobotFixes(
            np.concatenate([fixes.ids, np.array(ids, np.int64)]),
            np.concatenate([fixes.poses, np.array(poses)]),
            np.concatenate([fixes.reproj_px, np.full(k, np.nan)]),
            np.concatenate([fixes.sd, np.array(sds)]),
            np.concatenate([fixes.predicted, np.ones(k, bool)]),
        )

    def _update(self, i: int, t: float, pose: Array, sd: float) -> None:
        sigma = max(sd, 1e-5) / np.sqrt(2.0)
        r = np.array([sigma, sigma, sigma / (self.size / 2)]) ** 2  # per axis
        tr = self.tracks.get(i)
        if tr is None:  # first sight: position measured, rate unknown (≤ the robot's top speed)
            cov = np.zeros((3, 2, 2))
            cov[:, 0, 0] = r
            cov[:, 1, 1] = np.array([0.2, 0.2, 5.0]) ** 2
            self.tracks[i] = _Track(np.column_stack([pose, np.zeros(3)]), cov, t)
            return
        state, cov = _predict(tr, t)
        z = np.asarray(pose, float).copy()
        z[2] = state[2, 0] + (z[2] - state[2, 0] + np.pi) % (2 * np.pi) - np.pi  # unwrap θ
        innov = z - state[:, 0]
        s = cov[:, 0, 0] + r
        gain = cov[:, :, 0] / s[:, None]  # (3, 2)
        state = state + gain * innov[:, None]
        cov = cov - gain[:, :, None] * cov[:, 0, None, :]
        tr.state, tr.cov, tr.t, tr.missed = state, cov, t, 0
