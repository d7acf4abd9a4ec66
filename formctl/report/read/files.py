"""Reading the files of a results folder without raising: each reader returns what it found and
why not (one short line), for the report to show.

``summary.json`` is parsed here and validated against its model in
`formctl.results.schema`; a document that does not validate gives pydantic's first reason
(field path and message). Rows of ``metrics.csv`` / ``points.csv`` / ``ledger.jsonl`` are read
tolerantly through `VariantSummary` (`variant_row`): a value the model rejects counts as not
measured.
"""

from __future__ import annotations

import json
import re
import stat
from collections.abc import Mapping
from datetime import datetime
from pathlib import Path
from typing import Any, TypeVar

import pandas as pd
import yaml
from pydantic import BaseModel, ValidationError

from formctl.report.read.entries import Variant
from formctl.results.schema import VariantSummary, jsonable
from formctl.results.store import SUMMARY
from formctl.scenario.reader import SAFE_LOADER

#: The largest summary.json / scenario.yaml / sweep.yaml a report reads [bytes]; formctl writes
#: a few kB, so anything near this is not a formctl file.
MAX_DOCUMENT_BYTES = 16 * 2**20
#: The name of a timestamped results folder: ``YYYYMMDD-HHMMSS``, then optionally the run's
#: slugged ``--name`` (`formctl.results.store.slug`) and ``-k``.
STAMP = re.compile(r"^\d{8}-\d{6}(-[A-Za-z0-9_.-]+)?$")
Model = TypeVar("Model", bound=BaseModel)


def stamp_time(name: str) -> datetime | None:
    """The time in a folder name ``YYYYMMDD-HHMMSS[-name][-k]``, or None."""
    try:
        return datetime.strptime(name[:15], "%Y%m%d-%H%M%S") if STAMP.match(name) else None
    except ValueError:
        return None


def created_time(value: str | None, path: Path) -> datetime | None:
    """An ISO ``created`` time (naive), else the time in the folder's name, else None."""
    if value is not None:
        try:
            return datetime.fromisoformat(value).replace(tzinfo=None)
        except ValueError:
            pass
    return stamp_time(path.name)


def present(path: Path) -> bool:
    """Whether ``path`` is there at all (any kind of file); False when it cannot be looked at."""
    try:
        path.lstat()
    except OSError:
        return False
    return True


def unreadable(path: Path, limit: int | None = None) -> str:
    """Why ``path`` is not to be read ('' when it is a regular file within ``limit`` bytes): a
    missing file, a FIFO, device or folder (reading would block or never end), one that cannot
    be looked at, or one too large to be a formctl file."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return f"no {path.name}"
    except OSError as exc:
        return f"{path.name}: cannot read: {exc.strerror}"
    if not stat.S_ISREG(st.st_mode):
        return f"{path.name}: not a regular file"
    if limit is not None and st.st_size > limit:
        return f"{path.name}: {st.st_size / 2**20:.0f} MiB, too large to be a formctl file"
    return ""


def is_readable(path: Path) -> bool:
    """A regular file the report may open."""
    return not unreadable(path)


def json_file(path: Path) -> tuple[dict[str, Any] | None, str]:
    """(object, '') or (None, why)."""
    why = unreadable(path, MAX_DOCUMENT_BYTES)
    if why:
        return None, why
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, RecursionError) as exc:
        return None, f"{path.name}: cannot read: {type(exc).__name__}: {exc}"
    except json.JSONDecodeError as exc:
        return None, f"{path.name}: not valid JSON (line {exc.lineno}: {exc.msg})"
    if not isinstance(doc, dict):
        return None, f"{path.name}: expected a JSON object, found {type(doc).__name__}"
    return doc, ""


def validated(doc: Mapping[str, Any], model: type[Model]) -> tuple[Model | None, str]:
    """(``model`` of ``doc``, '') or (None, "summary.json: <field.path>: <message>"). NaN and
    ±inf count as missing (`jsonable`)."""
    try:
        return model.model_validate(jsonable(dict(doc))), ""
    except ValidationError as exc:
        errors = exc.errors()
        first = errors[0]
        where = ".".join(str(p) for p in first["loc"]) or "(document)"
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        return None, f"{SUMMARY}: {where}: {first['msg']}{more}"


def yaml_file(path: Path) -> tuple[dict[str, Any] | None, str, str]:
    """(mapping, text, '') or (None, text, why). Aliases are refused (a billion-laughs file
    would expand without bound)."""
    why = unreadable(path, MAX_DOCUMENT_BYTES)
    if why:
        return None, "", why
    try:
        text = path.read_text(encoding="utf-8")
        if "&" in text or "*" in text:
            events = yaml.parse(text, Loader=SAFE_LOADER)
            if any(isinstance(ev, yaml.AliasEvent) for ev in events):
                return None, text, f"{path.name}: uses YAML aliases, which formctl never writes"
        doc = yaml.load(text, Loader=SAFE_LOADER)
    except (OSError, UnicodeDecodeError, RecursionError) as exc:
        return None, "", f"{path.name}: cannot read: {type(exc).__name__}"
    except yaml.YAMLError as exc:
        return None, text, f"{path.name}: not valid YAML: {str(exc).splitlines()[0]}"
    if not isinstance(doc, dict):
        return None, text, f"{path.name}: expected a mapping"
    return doc, text, ""


def csv_file(path: Path) -> tuple[pd.DataFrame | None, str]:
    """(table, '') or (None, why)."""
    why = unreadable(path)
    if why:
        return None, why
    try:
        return pd.read_csv(path), ""
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        return None, f"{path.name}: cannot parse: {str(exc).splitlines()[0]}"


def ledger_rows(path: Path) -> tuple[list[dict[str, Any]], int]:
    """The points.csv rows in a sweep's ledger.jsonl and the number of finished batches; a torn
    or unreadable line is skipped (the file is only read, never repaired)."""
    rows: list[dict[str, Any]] = []
    batches = 0
    if unreadable(path):
        return rows, 0
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return rows, 0
    for line in text.splitlines():
        try:
            doc = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            continue
        if isinstance(doc, dict) and isinstance(doc.get("rows"), list):
            batches += 1
            rows += [r for r in doc["rows"] if isinstance(r, dict)]
    return rows, batches


def variant_row(row: Mapping[Any, Any]) -> Variant:
    """A row of metrics.csv or points.csv (other columns ignored) as a variant: empty cells,
    NaN and values `VariantSummary` rejects count as not measured (``diverged`` then False)."""
    given = {str(k): v for k, v in jsonable(dict(row)).items() if v is not None and v != ""}
    try:
        model = VariantSummary.model_validate(given)
    except ValidationError as exc:
        bad = {str(e["loc"][0]) for e in exc.errors() if e["loc"]}
        model = VariantSummary.model_validate({k: v for k, v in given.items() if k not in bad})
    return model.model_dump(by_alias=True)
