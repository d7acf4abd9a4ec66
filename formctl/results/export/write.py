"""`export_run`: one run folder → one export file (or bag directory), written atomically.

Default targets sit in the run folder beside ``timeseries.csv``: ``<scenario>.mcap``,
``<scenario>.rosbag2/`` (a directory, as ROS 2 bags are), ``timeseries.parquet``,
``timeseries-wide.csv``. There an export is derived data that formctl owns: exporting again
replaces it (same folder, same bytes). Anywhere else (``out``) the rule of
`formctl.results.target.claim` holds: an existing folder gets the export inside it under the
default name, and nothing that exists is replaced without ``force``.
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from formctl.errors import InputError, RunError
from formctl.results.export.run_data import RunData, read_run
from formctl.results.store import ResultFolder
from formctl.results.target import claim, replace_folder
from formctl.timing import phase

log = logging.getLogger(__name__)
#: ``progress(done, total)`` of an export
Progress = Callable[[int, int], None]

#: format → (what opens it, default file name pattern)
FORMATS: dict[str, tuple[str, str]] = {
    "mcap": ("Foxglove (3D scene, plots), mcap CLI", "{scenario}.mcap"),
    "rosbag2": ("ros2 bag info/play, rosbags, rqt_bag", "{scenario}.rosbag2"),
    "parquet": ("pandas, polars, DuckDB, Arrow", "timeseries.parquet"),
    "csv-wide": ("PlotJuggler, spreadsheets", "timeseries-wide.csv"),
}


@dataclass
class Exported:
    """Where an export was written and how many messages (or rows) each topic got."""

    path: Path
    format: str
    counts: dict[str, int] = field(default_factory=dict)


#: what `write_rosbag2` puts in a bag folder: a folder holding anything else is not replaced
_BAG_SUFFIXES = (".db3", ".db3-journal", ".db3-wal", ".db3-shm")


def is_bag_folder(path: Path) -> bool:
    """Whether ``path`` is a folder holding a rosbag2 (``metadata.yaml``) and nothing but the
    files a bag export writes there."""
    try:
        names = [p for p in path.iterdir()]
    except OSError:
        return False
    return any(p.name == "metadata.yaml" for p in names) and all(
        p.is_file()
        and not p.is_symlink()
        and (p.name == "metadata.yaml" or p.name.endswith(_BAG_SUFFIXES))
        for p in names
    )


def _bag(data: RunData, target: Path, progress: Progress | None) -> dict[str, int]:
    from formctl.results.export.rosbag import write_rosbag2

    counts: dict[str, int] = {}
    try:
        replace_folder(target, lambda path: counts.update(write_rosbag2(data, path, progress)))
    except sqlite3.Error as exc:  # a full disk or a lost folder, reported by sqlite
        raise RunError(f"{target}: cannot write the bag: {exc}") from None
    return counts


def export_run(
    run_dir: str | Path,
    fmt: str,
    out: str | Path | None = None,
    force: bool = False,
    progress: Progress | None = None,
) -> Exported:
    """Export the run folder ``run_dir`` as ``fmt`` (a key of `FORMATS`) to ``out`` (default:
    in the run folder; an existing folder: inside it). InputError for an unknown format, a
    folder that is not a run, or an ``out`` that exists (unless ``force``; a bag folder is
    replaced only by a bag). ``progress(done, total)``: ticks written of every variant's (MCAP
    and rosbag2, the slow ones)."""
    if fmt not in FORMATS:
        raise InputError(f"--format: unknown format {fmt!r} (one of {', '.join(FORMATS)})")
    with phase(log, f"read {run_dir}"):
        data = read_run(run_dir)
    default = data.folder / FORMATS[fmt][1].format(scenario=data.scenario.name)
    bag = fmt == "rosbag2"
    target = claim(out, default, force=force, folder_output=bag, owned_folder=is_bag_folder)
    folder = ResultFolder(target.parent)
    counts: dict[str, int] = {}
    if bag:
        counts = _bag(data, target, progress)
    elif fmt == "mcap":
        from formctl.results.export.mcap_file import write_mcap

        folder.write_file(
            target.name, lambda f: counts.update(write_mcap(data, f, progress)), binary=True
        )
    elif fmt == "parquet":
        from formctl.results.export.tables import write_parquet

        folder.write_file(target.name, lambda f: counts.update(write_parquet(data, f)), binary=True)
    else:
        from formctl.results.export.tables import write_wide_csv

        folder.write_file(target.name, lambda f: counts.update(write_wide_csv(data, f)))
    log.info("%s: %d messages or rows written to %s", fmt, sum(counts.values()), target)
    return Exported(target, fmt, counts)
