"""The only writer of ``results/``: run and sweep folders, atomic files, never an overwrite.

Layout::

    results/<scenario>/<YYYYmmdd-HHMMSS>[-name][-n]/   one `formctl run` or `formctl drive`
    results/sweeps/<scenario>-<params>/<YYYYmmdd-HHMMSS>[-n]/   one `formctl sweep`

A folder is created together with a file ``INCOMPLETE``; every file is written to a temporary
name in the same folder and renamed into place (atomic on POSIX), and ``INCOMPLETE`` is removed
last. An interrupted run therefore leaves either a complete folder or one that says it is not,
never a half-written CSV that looks finished. Readers (the report) treat a folder with
``INCOMPLETE`` as incomplete, whatever else it holds.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping
from datetime import datetime
from pathlib import Path
from typing import IO, Any

from formctl.errors import RunError
from formctl.results.schema import jsonable
from formctl.results.table import Columns, csv_chunks

INCOMPLETE = "INCOMPLETE"
_UMASK = os.umask(0)
os.umask(_UMASK)
SUMMARY = "summary.json"
#: Figure file formats, and the resolution of PNG figures [dpi].
FIGURE_FORMATS = ("png", "pdf", "svg")
PNG_DPI = 150
_FIGURE_METADATA: dict[str, dict[str, None]] = {
    "png": {"Software": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    "svg": {"Creator": None, "Date": None},
}


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "run"


def slug(name: str) -> str:
    """A run's ``--name`` as a folder-name part: each run of characters other than ASCII
    letters, digits, ``_``, ``.`` and ``-`` becomes one ``-``, no ``-`` or ``.`` at either end
    (``"μ = 0.1, tuned"`` → ``"0.1-tuned"``), at most 60 characters, never empty (``run``)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-.")[:60].strip("-.") or "run"


class ResultFolder:
    """One run or sweep folder, written file by file, atomically."""

    def __init__(self, path: Path):
        self.path = path

    @classmethod
    def fixed(cls, root: str | Path, *parts: str) -> ResultFolder:
        """Open ``root/<parts…>/`` under a fixed name, creating it; for outputs that are rebuilt
        in place from the other folders (``results/report/``). No INCOMPLETE marker: each file
        is still written atomically, and a reader never sees a half-written one."""
        path = Path(root).joinpath(*(_slug(p) for p in parts))
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunError(f"{path}: cannot create the folder: {exc.strerror}") from None
        return cls(path)

    @classmethod
    def create(
        cls, root: str | Path, *parts: str, now: datetime | None = None, name: str | None = None
    ) -> ResultFolder:
        """Make ``root/<parts…>/<timestamp>[-name][-n]/`` with its INCOMPLETE marker (``name``
        slugged: `slug`); never reuses one."""
        base = Path(root).joinpath(*(_slug(p) for p in parts))
        stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
        if name:
            stamp = f"{stamp}-{slug(name)}"
        try:
            base.mkdir(parents=True, exist_ok=True)
            for n in range(10_000):
                path = base / (stamp if n == 0 else f"{stamp}-{n}")
                try:
                    path.mkdir()
                except FileExistsError:
                    continue
                (path / INCOMPLETE).write_text("this folder was not finished\n")
                return cls(path)
        except OSError as exc:
            raise RunError(f"{base}: cannot create the results folder: {exc.strerror}") from None
        raise RunError(f"{base}: too many folders with the stamp {stamp}")

    @staticmethod
    def preflight(root: str | Path, need_bytes: int, what: str = "the results") -> None:
        """Check, before anything runs, that ``root`` can be created and written and has room
        for ``need_bytes`` (an estimate): a RunError naming the folder otherwise."""
        path = Path(root)
        try:
            path.mkdir(parents=True, exist_ok=True)
            fd, probe = tempfile.mkstemp(prefix=".formctl-probe.", dir=path)
            os.close(fd)
            os.unlink(probe)
            free = shutil.disk_usage(path).free
        except OSError as exc:
            raise RunError(f"{path}: cannot write {what} there: {exc.strerror}") from None
        if free < need_bytes:
            raise RunError(
                f"{path}: {free / 1e6:.1f} MB free, {what} need about {need_bytes / 1e6:.1f} MB"
            )

    def _atomic(self, name: str, write: Callable[[IO[Any]], object], binary: bool = False) -> Path:
        target = self.path / name
        tmp = ""
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
            os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are for sharing
            with os.fdopen(fd, "wb" if binary else "w", newline=None if binary else "") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, target)
        except BaseException as exc:
            if tmp and os.path.exists(tmp):
                os.unlink(tmp)
            if isinstance(exc, OSError):
                raise RunError(f"{target}: cannot write: {exc.strerror or exc}") from None
            raise
        return target

    def write_file(
        self, name: str, write: Callable[[IO[Any]], object], binary: bool = False
    ) -> Path:
        """Write ``name`` atomically with ``write(file)`` (a library's own writer: MCAP,
        Parquet, video); a failed write leaves no file behind."""
        return self._atomic(name, write, binary)

    def write_text(self, name: str, text: str) -> Path:
        return self._atomic(name, lambda f: f.write(text))

    def write_bytes(self, name: str, data: bytes) -> Path:
        def write(f: IO[Any]) -> None:
            f.write(data)

        return self._atomic(name, write, binary=True)

    def write_stream(self, name: str, write: Callable[[IO[Any]], object]) -> Path:
        """A file written by ``write(f)`` piece by piece into a binary file, atomically (a
        table too long to hold as one text, `formctl.sweep.points`)."""
        return self._atomic(name, write, binary=True)

    def write_json(self, name: str, obj: Any) -> Path:
        """Standard JSON (`formctl.results.schema.jsonable`: NaN and ±inf become null)."""
        return self.write_text(name, json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n")

    def write_csv(self, name: str, table: Columns | Any) -> Path:
        """A table as CSV: a mapping of columns (`formctl.results.table`, no pandas) or a pandas
        DataFrame, in the same format (``%.9g`` floats, no index)."""
        if isinstance(table, Mapping):  # formatted a slice of rows at a time (`csv_chunks`)

            def write(f: IO[Any]) -> None:
                for piece in csv_chunks(table):
                    f.write(piece)

            return self._atomic(name, write, binary=True)
        return self._atomic(name, lambda f: table.to_csv(f, index=False, float_format="%.9g"))

    def write_figure(self, name: str, fig: Any, dpi: int = PNG_DPI) -> Path:
        """Save a matplotlib Figure in the format its name ends with (`FIGURE_FORMATS`: PNG at
        ``dpi``, or vector PDF / SVG), with no date or version metadata and a fixed SVG id
        salt: same input, same bytes."""
        fmt = Path(name).suffix.lstrip(".")
        if fmt not in FIGURE_FORMATS:
            raise ValueError(f"{name}: figure format not in {FIGURE_FORMATS}")

        def save(f: IO[Any]) -> None:
            import matplotlib  # only for its rc_context; the figure brought matplotlib already

            if fmt == "png":  # savefig's bytes in one draw instead of two
                from formctl.figures.encode import write_png

                write_png(fig, f, dpi, _FIGURE_METADATA[fmt])
                return
            with matplotlib.rc_context({"svg.hashsalt": "formctl"}):
                fig.savefig(f, format=fmt, dpi=dpi, metadata=_FIGURE_METADATA[fmt])

        return self._atomic(name, save, binary=True)

    def append_line(self, name: str, obj: Any) -> None:
        """Append one JSON line and flush it to disk (sweep ledgers)."""
        line = json.dumps(jsonable(obj), allow_nan=False) + "\n"
        try:
            with open(self.path / name, "a", encoding="utf-8") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            raise RunError(f"{self.path / name}: cannot append: {exc.strerror or exc}") from None

    def remove_except(self, under: str, keep: set[str]) -> None:
        """Delete the files in ``<folder>/<under>/`` whose names are not in ``keep`` (stale
        figures of a rebuilt report); sub-folders and other places are never touched."""
        sub = self.path / under
        if not sub.is_dir():
            return
        for p in sub.iterdir():
            if p.is_file() and p.name not in keep:
                p.unlink(missing_ok=True)

    def read_lines(self, name: str) -> list[Any]:
        """The JSON lines of ``name`` (a sweep ledger), oldest first. A torn last line — the
        process was killed while appending it — is cut off the file, so that the next
        `append_line` starts on a line of its own; unreadable complete lines are skipped."""
        return list(self.iter_lines(name))

    def iter_lines(self, name: str) -> Iterator[Any]:
        """`read_lines` one line at a time, without reading the whole file at once (the torn
        last line is cut when the iteration reaches it)."""
        path = self.path / name
        if not path.exists():
            return
        end = 0
        torn = False
        with open(path, "rb") as f:
            for line in f:
                if not line.endswith(b"\n"):
                    torn = True
                    break
                end += len(line)
                with contextlib.suppress(ValueError):
                    yield json.loads(line)
        if torn:
            with open(path, "r+b") as f:
                f.truncate(end)
                f.flush()
                os.fsync(f.fileno())

    def finish(self) -> None:
        """Mark the folder complete (removes INCOMPLETE)."""
        marker = self.path / INCOMPLETE
        if marker.exists():
            marker.unlink()

    @property
    def complete(self) -> bool:
        return not (self.path / INCOMPLETE).exists()
