"""A recording to identify a plant from: N robots' poses and commands at a fixed control
period, read from a formctl run or drive folder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl.errors import InputError
from formctl.scenario.reader import SAFE_LOADER

Array = NDArray[Any]  # float arrays; shapes are in the docstrings


CHANNELS = ("v", "omega")


#: A tick interval off the period by more than this fraction of it is late (`Recording.late`):
#: a drive that meets its deadlines keeps every interval within about 7 % of the period (21.4 ms
#: at most of 20 on excite3); one that missed a deadline waited 70 ms or more.
OFF_PERIOD = 0.25


@dataclass(frozen=True)
class Recording:
    """N robots' recording at a fixed control period.

    dt [s]; pose (N, T, 3) [m, m, rad]; u (N, T, 2) commands [m/s, rad/s]; m (N, T, 2) the
    disturbance [m/s, rad/s], or None where it is unknown; substeps: of the simulator;
    half_axle (N,) [m]: half of each robot's wheel base L/2 (the wheel channels' conversion);
    commands: the file the commands were read from (``link.csv``: the wheels a drive sent);
    mps (N,) [m/step]: each wheel's travel per motor step; late (T − 1,) bool: the ticks whose
    interval was off the period by more than `OFF_PERIOD` (a drive that missed deadlines), or
    None where every tick kept it."""

    dt: float
    pose: Array
    u: Array
    m: Array | None
    substeps: int = 1
    half_axle: Array | None = None
    commands: str = "timeseries.csv"
    mps: Array | None = None
    late: Array | None = None

    def kept(self, box: int = 1) -> Array | None:
        """Weights (T − 1,) of the velocity samples a fixed-period plant explains: 0 within
        ``box`` samples of a late tick (over a late interval the robots ran their commands
        longer than one period, and a box average of ``box`` samples spreads it), 1
        elsewhere; None where no tick was late."""
        if self.late is None or not self.late.any():
            return None
        near = np.convolve(self.late.astype(float), np.ones(2 * box + 1), mode="same")
        return (near == 0).astype(float)

    def steps(self) -> Array:
        """Each robot's wheel travel per motor step (N, 1) [m/step] (the e-puck2's where the
        recording names none)."""
        if self.mps is not None:
            return np.asarray(self.mps, float).reshape(-1, 1)
        return geometry([], self.pose.shape[0])[1].reshape(-1, 1)

    def axles(self) -> Array:
        """L/2 (N, 1) [m] of each robot (the e-puck2's where the recording names none)."""
        if self.half_axle is not None:
            return np.asarray(self.half_axle, float).reshape(-1, 1)
        from formctl.scenario.sections import RobotConfig

        half = RobotConfig.model_fields["axle"].default / 2.0
        return np.full((self.pose.shape[0], 1), half)

    def velocities(self) -> Array:
        """The body velocities (N, T − 1, 2) [m/s, rad/s] over each tick, from the poses."""
        return self._motion()[..., :2]

    def lateral(self) -> Array:
        """The sideways velocity (N, T − 1) [m/s] (left of the heading) over each tick: the
        chord's part along the mid-tick normal, over the arc's sinc like v."""
        return self._motion()[..., 2]

    def _motion(self) -> Array:
        x, y, psi = (self.pose[..., i] for i in range(3))
        dpsi = np.angle(np.exp(1j * np.diff(psi, axis=1)))
        mid = psi[:, :-1] + dpsi / 2.0
        dx, dy = np.diff(x, axis=1), np.diff(y, axis=1)
        sinc = np.sinc(dpsi / (2.0 * np.pi))
        chord = dx * np.cos(mid) + dy * np.sin(mid)
        side = -dx * np.sin(mid) + dy * np.cos(mid)
        return np.stack([chord / sinc, dpsi, side / sinc], axis=-1) / self.dt


def read_run(folder: Path, variant: str = "adaptive", link: bool = True) -> Recording:
    """The recording of ``variant`` in a formctl results folder (``timeseries.csv``; dt and
    substeps from its ``scenario.yaml`` where it has one, else from the time column). Its m(t)
    is known in a simulated run; in a drive of real robots (``summary.json`` ``backend:
    robots``) it is not, whatever the m columns hold. The commands are the wheels the drive
    sent where the folder has a ``link.csv`` (`formctl.identify.sent`), else the controller's
    (v, ω); ``link=False``: the controller's always."""
    import pandas as pd
    import yaml

    csv = folder / "timeseries.csv"
    if not csv.is_file():
        raise InputError(f"{folder}: no timeseries.csv (not a formctl run or drive folder)")
    try:
        ts = pd.read_csv(csv)
    except (OSError, ValueError) as exc:
        raise InputError(f"{csv}: unreadable: {exc}") from None
    need = {"t", "robot", "x", "y", "psi", "v", "omega"}
    if missing := sorted(need - set(ts.columns)):
        raise InputError(f"{csv}: missing column(s) {', '.join(missing)}")
    if "variant" in ts.columns:
        names = list(dict.fromkeys(ts["variant"].astype(str)))
        if variant not in names:
            raise InputError(f"{csv}: no variant {variant!r} (it holds {', '.join(names)})")
        ts = ts[ts["variant"].astype(str) == variant]
    if ts.empty:
        raise InputError(f"{csv}: no rows" + (f" of variant {variant!r}" if variant else ""))
    robots = sorted(ts["robot"].unique())
    frames = [ts[ts["robot"] == r].sort_values("t") for r in robots]
    try:
        t = frames[0]["t"].to_numpy(float)
    except (TypeError, ValueError):
        raise InputError(f"{csv}: t: not numbers on every row") from None
    if len(t) < 50 or any(len(f) != len(t) for f in frames):
        raise InputError(f"{csv}: needs ≥ 50 ticks per robot, every robot on the same ticks")
    substeps = 1
    half_axle = mps = None
    dt = float(np.median(np.diff(t)))
    spec = folder / "scenario.yaml"
    if spec.is_file():
        try:
            doc = yaml.load(spec.read_text(), Loader=SAFE_LOADER) or {}
            time = doc.get("time", {})
            scenario_dt = float(time.get("dt", dt))
            substeps = int(time.get("substeps", 1))
            half_axle, mps = geometry(doc.get("robots") or [], len(robots))
        except (yaml.YAMLError, AttributeError, TypeError, ValueError):
            raise InputError(f"{spec}: unreadable time or robots section") from None
        if not abs(dt - scenario_dt) <= 0.1 * scenario_dt:
            raise InputError(
                f"{csv}: its ticks are {dt:g} s apart, the scenario's dt is {scenario_dt:g} s"
            )
        dt = scenario_dt
    if not dt > 0:
        raise InputError(f"{csv}: t does not advance")

    def cols(*names: str) -> Array:
        try:
            return np.stack([f[list(names)].to_numpy(float) for f in frames])
        except (TypeError, ValueError):
            raise InputError(f"{csv}: {', '.join(names)}: not numbers on every row") from None

    pose, u = cols("x", "y", "psi"), cols("v", "omega")
    commands = "timeseries.csv"
    if link and (folder / "link.csv").is_file():
        from formctl.identify.sent import sent_commands

        if half_axle is None or mps is None:
            half_axle, mps = geometry([], len(robots))
        u = sent_commands(folder / "link.csv", len(t), half_axle, mps)
        commands = "link.csv"
    m = cols("m_v", "m_omega") if {"m_v", "m_omega"} <= set(ts.columns) else None
    if m is not None and (not np.isfinite(m).all() or _robots(folder)):
        m = None
    if not (np.isfinite(pose).all() and np.isfinite(u).all()):
        raise InputError(
            f"{csv}: poses and commands must be finite on every tick (a drive's stale truth "
            "poses are empty)"
        )
    late = np.abs(np.diff(t) - dt) > OFF_PERIOD * dt
    return Recording(
        dt=dt, pose=pose, u=u, m=m, substeps=max(substeps, 1), half_axle=half_axle,
        commands=commands, mps=mps, late=late if late.any() else None,
    )  # fmt: skip


def geometry(entries: list[Any], n: int) -> tuple[Array, Array]:
    """L/2 and the wheel's travel per step (N,) [m, m/step] of a scenario file's ``robots``
    list (the e-puck2's where it names none)."""
    from formctl.scenario.sections import RobotConfig

    fields = RobotConfig.model_fields
    half, mps = [], []
    for i in range(n):
        entry = (entries[i] if i < len(entries) else None) or {}
        axle = float(entry.get("axle", fields["axle"].default))
        radius = float(entry.get("wheel_radius", fields["wheel_radius"].default))
        steps = float(entry.get("steps_per_rev", fields["steps_per_rev"].default))
        if not (axle > 0 and radius > 0 and steps > 0):
            raise ValueError("axle, wheel_radius and steps_per_rev must be positive")
        half.append(axle / 2.0)
        mps.append(2.0 * np.pi * radius / steps)
    return np.array(half), np.array(mps)


def _robots(folder: Path) -> bool:
    """Whether ``folder`` is a `formctl drive` of real robots (its m(t) is not known)."""
    import json

    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and summary.get("backend") == "robots"
