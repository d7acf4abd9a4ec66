"""Memory estimates of simulations, checked against documented limits before anything runs.

The estimates are upper bounds measured on this code (``/usr/bin/time`` on `formctl run`):

* a kept time series costs `SAMPLE_BYTES` per tick × robot × variant (the recorder's blocks,
  their concatenation and the DataFrame of ``timeseries.csv``; measured ≈ 410 B);
* every scenario × robot of a batch costs `LANE_BYTES` (the recorder's block buffer of 256
  ticks × 17 channels, the controller's and simulator's state);
* a path lookup table costs `PATH_ROW_BYTES` per millimetre of path and of its extensions
  (table and differences, 6 floats each, and the transient dense polyline);
* a sweep holds `ROW_BYTES` per point × seed × variant: its plan, the summary's columns of the
  row, and the summary's share at the end (points.csv is streamed from the ledger; measured
  0.75 kB per run at 10⁶ runs without the baseline, whole process, docs/explanation/performance.md
  "Memory").

`check` refuses (exit 2, `InputError`) an estimate over the limit unless ``yes``, and one over
the machine's memory (`ceiling`: physical RAM, or a lower RLIMIT_AS) even with ``yes``.
"""

from __future__ import annotations

import os

from formctl.errors import InputError
from formctl.scenario import Scenario

SAMPLE_BYTES = 600
LANE_BYTES = 40_000
PATH_ROW_BYTES = 300
ROW_BYTES = 1_000

#: Estimated memory a `formctl run` may take without ``--yes`` [bytes].
MAX_RUN_BYTES = 2_000_000_000
#: Estimated memory a `formctl sweep` may take without ``--yes`` [bytes].
MAX_SWEEP_BYTES = 2_000_000_000
#: Robot-ticks (ticks × robots × variants, summed over units) a sweep may simulate without
#: ``--yes``: about 5 h at the ~5 × 10^5 robot-ticks/s of `formctl sweep mu` on one core
#: (41 points × 2 variants × 6000 ticks × 3 robots in 3 s, docs/how-to/sweep.md).
MAX_SWEEP_ROBOT_TICKS = 10_000_000_000


#: `ceiling` where the platform tells neither its RAM nor a limit: no machine bound [bytes].
UNKNOWN_CEILING = 1 << 62


def ceiling() -> int:
    """The memory this process can have at most [bytes]: physical RAM or RLIMIT_AS, the lower.

    Both are POSIX (``os.sysconf``, the ``resource`` module); where one is missing (Windows)
    the other bounds alone, and where both are, `UNKNOWN_CEILING`: only the documented limits
    (`MAX_RUN_BYTES`, …) are checked then."""
    try:
        phys = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows), or no such name
        phys = UNKNOWN_CEILING
    try:
        import resource
    except ImportError:  # not POSIX: no RLIMIT_AS to respect
        return phys
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    return min(phys, soft) if soft != resource.RLIM_INFINITY else phys


def path_bytes(s: Scenario) -> int:
    """Upper estimate of one path table of ``s`` [bytes]."""
    reach = s.formation.extent() + 2.0
    return int((s.trajectory.arc_length_bound() + 2 * reach) / 0.001 * PATH_ROW_BYTES)


def run_bytes(s: Scenario, variants: int, keep: bool = True) -> int:
    """Upper estimate of simulating ``variants`` of ``s`` in one batch [bytes]."""
    lanes = variants * s.formation.robots
    series = s.time.ticks * lanes * SAMPLE_BYTES if keep else 0
    return series + lanes * LANE_BYTES + path_bytes(s)


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def check(need: int, limit: int, yes: bool, what: str, how: str) -> None:
    """Refuse ``need`` bytes over ``limit`` without ``yes``, over `ceiling` always."""
    top = ceiling()
    if need > top:
        raise InputError(f"{what} needs about {_gb(need)} of memory; this machine has {_gb(top)}")
    if need > limit and not yes:
        raise InputError(
            f"{what} needs about {_gb(need)} of memory, over the {_gb(limit)} limit; {how}"
        )
