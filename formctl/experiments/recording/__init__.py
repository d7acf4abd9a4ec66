"""Poses from an external recording, per robot, for `formctl evaluate`.

Sources (chosen by the path):

* a rosbag2 directory (``metadata.yaml``; sqlite3 or mcap storage) or a ROS 1 ``.bag``
  (`bags`);
* an ``.mcap`` file with ROS 2 (cdr) or JSON messages (`mcap_read`);
* a ``.csv`` with columns ``t, robot, x, y`` and optionally ``psi`` (formctl's own
  ``timeseries.csv`` included: ``variant`` then selects the variant), or a ``.jsonl`` file, one
  object ``{"t", "robot", "x", "y", "psi"?}`` per line (`tables`).

Message types: ``geometry_msgs/PoseStamped``, ``nav_msgs/Odometry``, ``tf2_msgs/TFMessage``
(one source per ``child_frame_id``) and Foxglove's ``PoseInFrame`` in JSON. A message's time is
its header stamp, or the log time when the stamp is zero. Heading ψ is the yaw of the
quaternion. ``mapping`` names the source of each robot: a topic, a TF child frame, or a ``robot``
value of a table; without one, the names `default_mapping` knows (a table's robots 0…N−1, a
formctl export's ``/<variant>/robot<i>/pose``, ``/robot<i>/pose``, a TF frame ``robot<i>``).

Every reader stays within `limits` (sizes checked before they are allocated, decompression cut
at the declared size) and ends any problem in one line (`InputError`). A pose whose x, y or ψ is
not finite (NaN, inf, blank: an occluded marker) is kept as missing (NaN), never dropped, so
that `formctl.experiments.evaluate` can count what the recording does not have.

With ``commands`` the readers also collect the commands sent to the robots (`commands`:
``geometry_msgs/Twist`` and ``TwistStamped``, a table's ``v``, ``omega``) for
`formctl identify`; ``mapping`` then names each robot's command source as well (a topic, or
the same table ``robot`` value as its poses).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from numpy.typing import NDArray

from formctl.errors import InputError
from formctl.experiments.recording.samples import POSE_TYPES as POSE_TYPES
from formctl.experiments.recording.samples import Samples

Array = NDArray[Any]
#: robot index → (t [s], x [m], y [m], ψ [rad]) samples, each (K,), sorted by t; x, y, ψ NaN
#: where the pose is missing
Tracks = dict[int, tuple[Array, Array, Array, Array]]
#: robot index → (t (K,) [s], u (K, 2) [m/s, rad/s]) commands, sorted by t
Commanded = dict[int, tuple[Array, Array]]
#: what each kind of recording is called in ``summary.json`` ``recording.format``
FORMATS = ("rosbag2", "bag", "mcap", "csv", "jsonl")


@dataclass(frozen=True)
class Recording:
    """The tracks of robots 0…N−1 and where they came from: the file, its format (`FORMATS`)
    and the source of each robot (``mapping``: source → robot index); ``commanded``: each
    robot's commands, where they were read."""

    path: Path
    format: str
    mapping: dict[str, int]
    tracks: Tracks = field(repr=False)
    commanded: Commanded = field(default_factory=dict, repr=False)
    #: the formctl variant read (of a table, or of an export's topics), else None
    variant: str | None = None

    def source(self) -> dict[str, Any]:
        """``summary.json`` ``recording``: file, format, mapping (and the variant read)."""
        out = {"file": str(self.path), "format": self.format, "mapping": dict(self.mapping)}
        return out | ({"variant": self.variant} if self.variant is not None else {})


def recording_format(p: Path) -> str:
    """The `FORMATS` entry of the recording at ``p`` (an `InputError` for none)."""
    if p.is_dir():
        return "rosbag2"
    kind = {".bag": "bag", ".mcap": "mcap", ".csv": "csv", ".jsonl": "jsonl", ".ndjson": "jsonl"}
    if p.suffix not in kind:
        raise InputError(f"{p}: unknown recording kind (rosbag2 folder, .bag, .mcap, .csv, .jsonl)")
    return kind[p.suffix]


def read_samples(p: Path, fmt: str, variant: str | None = None, commands: bool = False) -> Samples:
    """Every pose (and with ``commands`` every command) of the recording at ``p`` by source;
    one-line `InputError` for any problem."""
    from formctl.experiments.recording.bags import from_bag
    from formctl.experiments.recording.mcap_read import from_mcap
    from formctl.experiments.recording.tables import from_csv, from_jsonl

    samples = Samples(str(p), commands)
    try:
        if fmt in ("rosbag2", "bag"):
            from_bag(p, samples)
        elif fmt == "mcap":
            from_mcap(p, samples)
        elif fmt == "csv":
            from_csv(p, samples, variant)
        else:
            from_jsonl(p, samples, variant)
    except InputError:
        raise
    except (MemoryError, RecursionError) as exc:
        raise InputError(f"{p}: unreadable recording: {type(exc).__name__}") from None
    except Exception as exc:  # a library's parse error: one line, not a traceback
        reason = " ".join(str(exc).split())[:300] or type(exc).__name__
        raise InputError(f"{p}: unreadable recording: {reason}") from None
    return samples


def _have(sources: dict[str, Any]) -> str:
    """The first eight source names, one line: a name with a line break or another character
    that does not print is shown quoted with its escapes (``'a\\n'``)."""
    return ", ".join(n if n.isprintable() else repr(n) for n in sorted(sources)[:8]) or "none"


def read_recording(
    path: str | Path,
    mapping: dict[str, int] | None,
    robots: int,
    variant: str | None = None,
    commands: bool = False,
) -> Recording:
    """The samples of robots 0…robots−1 from the recording at ``path``; with ``commands``
    their commands too, each robot's from the source ``mapping`` maps to it that has them."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such recording")
    fmt = recording_format(p)
    samples = read_samples(p, fmt, variant, commands)
    sent = samples.commands.by_source if samples.commands is not None else {}
    if mapping is None:
        mapping, exported = default_mapping(samples.by_source, robots, variant, p)
        variant = exported or samples.variant
    else:
        variant = samples.variant
    tracks: Tracks = {}
    commanded: Commanded = {}
    for src, idx in mapping.items():
        if not 0 <= idx < robots:
            raise InputError(f"--map {src}={idx}: robot index not in 0…{robots - 1}")
        if src not in samples.by_source and src not in sent:
            with_commands = f"; with commands: {_have(sent)}" if commands else ""
            kinds = "poses or commands" if commands else "poses"
            raise InputError(
                f"{p}: no {kinds} from {src!r} (sources with poses: "
                f"{_have(samples.by_source)}{with_commands})"
            )
        if src in samples.by_source:
            if idx in tracks:
                raise InputError(f"--map {src}={idx}: robot {idx} is mapped twice")
            tracks[idx] = samples.track(src)
        if src in sent and samples.commands is not None:
            if idx in commanded:
                raise InputError(f"--map {src}={idx}: robot {idx}'s commands are mapped twice")
            commanded[idx] = samples.commands.track(src)
    absent = sorted(set(range(robots)) - set(tracks))
    if absent:
        raise InputError(
            f"no poses for robot(s) {absent}: map a source to each (--map SOURCE=INDEX)"
        )
    if commands:
        if not sent:
            raise InputError(
                f"{p}: no commands (geometry_msgs/Twist or TwistStamped messages, a table's v "
                "and omega columns): identify needs the commands the robots were sent"
            )
        if unsent := sorted(set(range(robots)) - set(commanded)):
            raise InputError(
                f"no commands for robot(s) {unsent}: map a command source to each (--map "
                f"/robot0/cmd_vel=0; sources with commands: {_have(sent)})"
            )
    return Recording(p, fmt, dict(mapping), tracks, commanded, variant)


#: The topic of a robot's true pose in formctl's exports (MCAP, rosbag2): variant, robot.
EXPORTED = re.compile(r"/([^/]+)/robot(\d+)/pose")
#: The names that make a robot's source without ``--map``, tried in this order (i: the robot).
NAMED = ("{i}", "/robot{i}/pose", "robot{i}")


def default_mapping(
    sources: dict[str, Any], robots: int, variant: str | None, p: Path
) -> tuple[dict[str, int], str | None]:
    """Each robot's source when ``--map`` names none, and the formctl variant it is of: a
    table's robots 0…N−1; a formctl export's ``/<variant>/robot<i>/pose`` (``variant``, else the
    first variant the recording holds); ``/robot<i>/pose``; a TF child frame ``robot<i>``. The
    first of these that names every robot; else an `InputError` asking for ``--map``."""
    held = [m[1] for s in sources if (m := EXPORTED.fullmatch(s)) and m[2] == "0"]
    variants = list(dict.fromkeys(held))
    if variant is not None and variants and variant not in variants:
        raise InputError(f"{p}: no variant {variant!r} (has {', '.join(variants[:8])})")
    tried: list[tuple[str, str | None]] = [(NAMED[0], None)]
    tried += [(f"/{v}/robot{{i}}/pose", v) for v in ([variant] if variant else variants)]
    tried += [(form, None) for form in NAMED[1:]]
    for form, of in tried:
        names = [form.format(i=i) for i in range(robots)]
        if all(name in sources for name in names):
            return {name: i for i, name in enumerate(names)}, of
    forms = ", ".join(form.replace("{i}", "<i>") for form, _ in tried)
    raise InputError(
        f"{p}: no source named for each of robots 0…{robots - 1} ({forms}): map a source to "
        f"each (--map SOURCE=INDEX; sources with poses: {_have(sources)})"
    )
