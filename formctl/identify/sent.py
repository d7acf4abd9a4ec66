"""The commands a `formctl drive` sent: the wheel speeds of its ``link.csv``, after the wheel
commander's rate limits, saturation and whole steps, as body velocities.

A drive's ``timeseries.csv`` holds the controller's (v, ω); what reached the robots is the
wheel commander's output (`formctl.backends.epuck.wheels.WheelCommander`), which ramps a step
over v/accel_v and rounds it to whole steps/s. Fitted against the controller's command, that
ramp is lag and delay the robot does not have; against the wheels sent, it is not. Row k of a
robot in ``timeseries.csv`` is the command that ``link.csv``'s tick k + 1 carried.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from formctl.errors import InputError
from formctl.identify.wheels import Array, to_body


def sent_commands(csv: Path, ticks: int, half_axle: Array, mps: Array) -> Array:
    """(v, ω) (N, T, 2) [m/s, rad/s] of the wheels ``link.csv`` at ``csv`` says were sent to N
    robots over T ticks; half_axle, mps (N,) [m, m/step]. InputError naming the file where it
    does not cover every robot on ticks 1 … T."""
    import pandas as pd

    try:
        link = pd.read_csv(csv)
    except (OSError, ValueError) as exc:
        raise InputError(f"{csv}: unreadable: {exc}") from None
    need = {"tick", "robot", "left", "right"}
    if missing := sorted(need - set(link.columns)):
        raise InputError(f"{csv}: missing column(s) {', '.join(missing)}")
    n = len(half_axle)
    out = np.empty((n, ticks, 2))
    for i in range(n):
        rows = link[link["robot"] == i].sort_values("tick")
        try:
            tick = rows["tick"].to_numpy(int)
            wheels = rows[["left", "right"]].to_numpy(float)
        except (TypeError, ValueError):
            raise InputError(f"{csv}: tick, left, right: not numbers on every row") from None
        if not np.array_equal(tick, np.arange(1, ticks + 1)):
            raise InputError(
                f"{csv}: robot {i} has {len(tick)} ticks, timeseries.csv {ticks} (ticks 1 … "
                f"{ticks} expected)"
            )
        if not np.isfinite(wheels).all():
            raise InputError(f"{csv}: left, right: not finite on every row of robot {i}")
        out[i] = wheels * mps[i]
    return to_body(out, np.asarray(half_axle, float).reshape(-1, 1))
