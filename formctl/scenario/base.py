"""The base of every scenario section (`Model`: unknown keys and NaN/infinity refused) and the
physical limits the sections check, each with its reason."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict


class Model(BaseModel):
    """A scenario section: unknown keys and non-finite numbers are errors."""

    model_config = ConfigDict(
        extra="forbid", validate_assignment=False, frozen=False, allow_inf_nan=False
    )


def at_least(low: float, unit: str) -> Any:
    """A floor above zero, checked after ``gt=0`` so that a negative value still reads
    "greater than 0"."""

    def check(value: float) -> float:
        if value < low:
            raise ValueError(f"{value:g} {unit} is below the smallest allowed, {low:g} {unit}")
        return value

    return check


# Physical bounds. They refuse typos and values a simulation cannot hold (a denormal dt, a path
# of 10^9 m), not unusual experiments; each field's description gives its reason.

#: Longest run [s]: 6 h, twice an e-puck battery; the time series grows with it.
MAX_DURATION = 21_600.0
#: Shortest control period [s]: 10 µs, 100x faster than any pose tracker; smaller is a typo.
MIN_DT = 1e-5
#: Longest path (arc length, sinusoid bound or polyline/spline chords) [m]: its lookup table has
#: one row per millimetre (`formctl.trajectory`), 200 m is 200,000 rows per geometry.
MAX_PATH_M = 200.0
#: Farthest robot from the leader [m]: the path table is extended by it at both ends.
MAX_EXTENT_M = 100.0
#: Largest coordinate of a waypoint, offset or initial pose [m].
MAX_COORD_M = 1_000.0
#: Largest disturbance amplitude or bias [m/s or rad/s]: 100x an e-puck's top speed.
MAX_DISTURBANCE = 100.0


T = TypeVar("T")


def per_robot(entries: Sequence[T], i: int, default: T) -> T:
    """Robot i's entry of a per-robot list of a scenario, which holds one entry for all robots
    or one per robot (the model's validator checks the length); ``default`` when it is empty."""
    if not entries:
        return default
    return entries[0] if len(entries) == 1 else entries[i]
