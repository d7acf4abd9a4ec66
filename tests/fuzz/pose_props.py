"""Property checks over tracker pose messages, run by `tests/fuzz/test_poses.py` in a child
process under a memory limit (``python -m tests.fuzz.pose_props``): random bytes, random JSON,
deeply nested JSON and well-formed messages through `parse_message` and the tracker sources.

Prints one JSON line: examples tried per property, tracebacks (exceptions other than the
parser's own rejection) and the worst resident memory [MiB].
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formctl.backends.epuck.messages import MAX_MESSAGE, MessageError, parse_message
from formctl.backends.epuck.sanity import PoseSanity
from formctl.backends.epuck.trackers import FileSource, StreamSource
from formctl.errors import InputError

EXAMPLES = int(os.environ.get("POSE_FUZZ_EXAMPLES", "100"))
BUDGET = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=list(HealthCheck),
)
tried: dict[str, int] = {}
failures: list[str] = []

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20),
    lambda inner: (
        st.lists(inner, max_size=5)
        | st.dictionaries(
            st.sampled_from(["t", "id", "x", "y", "theta", "robots"]) | st.text(max_size=5),
            inner,
            max_size=6,
        )
    ),
    max_leaves=40,
)
finite = st.floats(-1e3, 1e3, allow_nan=False)
entry = st.fixed_dictionaries(
    {"id": st.integers(0, 3), "x": finite, "y": finite, "theta": finite},
    optional={"t": st.floats(0, 1e10, allow_nan=False)},
)
valid = entry | st.builds(
    lambda t, robots: {"t": t, "robots": robots},
    st.floats(0, 1e10, allow_nan=False),
    st.lists(entry, min_size=1, max_size=4),
)


def _nested(depth: int, opener: str) -> bytes:
    close = {"[": "]", "{": "}"}
    if opener == "{":
        return ('{"x":' * depth + "0" + "}" * depth).encode()
    return (opener * depth + close[opener] * depth).encode()


def check(data: bytes, name: str) -> None:
    """parse_message gives records of finite numbers, or raises MessageError; nothing else."""
    tried[name] = tried.get(name, 0) + 1
    try:
        records = parse_message(data)
    except MessageError:
        return
    except BaseException:  # noqa: BLE001 - what this whole file is looking for
        failures.append(f"{name}: {data[:80]!r}: {traceback.format_exc(limit=3)}")
        return
    for rid, t, x, y, theta in records:
        ok = isinstance(rid, int) and not isinstance(rid, bool)
        ok = ok and all(math.isfinite(v) for v in (x, y, theta))
        ok = ok and (t is None or math.isfinite(t))
        if not ok:
            failures.append(f"{name}: accepted a bad record {(rid, t, x, y, theta)!r}")


@BUDGET
@given(st.binary(max_size=MAX_MESSAGE + 64))
def random_bytes(data: bytes) -> None:
    check(data, "random bytes")


@BUDGET
@given(json_values)
def random_json(value: Any) -> None:
    check(json.dumps(value).encode(), "random JSON")


@BUDGET
@given(st.integers(1, MAX_MESSAGE // 2), st.sampled_from(["[", "{"]))
def nested_json(depth: int, opener: str) -> None:
    check(_nested(depth, opener), "nested JSON")


@BUDGET
@given(valid)
def well_formed(msg: dict[str, Any]) -> None:
    tried["well-formed"] = tried.get("well-formed", 0) + 1
    try:
        records = parse_message(json.dumps(msg).encode())
    except BaseException:  # noqa: BLE001
        failures.append(f"well-formed rejected: {msg!r}: {traceback.format_exc(limit=2)}")
        return
    entries = msg.get("robots", [msg])
    if [r[0] for r in records] != [e["id"] for e in entries]:
        failures.append(f"well-formed misread: {msg!r} → {records!r}")


@BUDGET
@given(st.lists(st.binary(max_size=300) | json_values.map(lambda v: json.dumps(v).encode())))
def through_the_sources(lines: list[bytes]) -> None:
    """A stream and a replayed file of any lines, with pose sanity on: never raises, but for
    one `InputError` line naming a NUL byte when the lines hold one (not JSON lines at all)."""
    tried["sources"] = tried.get("sources", 0) + 1
    sanity = PoseSanity(top_speed=(0.13, 0.13))
    blob = b"\n".join(lines) + b"\n"
    r, w = os.pipe()
    try:
        os.write(w, blob[:60000])
        os.close(w)
        w = -1
        stream = StreamSource(r, ids=[0, 1], sanity=sanity)
        for k in range(3):
            stream.read(1.0 + k)
        with tempfile.NamedTemporaryFile(suffix=".jsonl") as f:
            f.write(blob)
            f.flush()
            src = FileSource(f.name, ids=[0, 1], sanity=sanity)
            src.start(0.0)
            for now in (0.0, 1.0, 1e3, 1e9):
                src.read(now)
            src.close()
    except InputError as exc:
        nul = b"\0" in blob
        if not (nul and len(exc.problems) == 1 and "a NUL byte" in exc.problems[0]):
            failures.append(f"sources: {blob[:80]!r}: {exc.problems}")
    except BaseException:  # noqa: BLE001
        failures.append(f"sources: {blob[:80]!r}: {traceback.format_exc(limit=3)}")
    finally:
        os.close(r)
        if w >= 0:
            os.close(w)


def _peak_mib() -> float:
    """This process's peak resident memory [MiB] (VmHWM: since exec, unlike ru_maxrss, which
    a child inherits from the process that forked it)."""
    for line in Path("/proc/self/status").read_text(encoding="ascii").splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _rss_mib() -> float:
    """This process's resident memory now [MiB] (VmRSS)."""
    for line in Path("/proc/self/status").read_text(encoding="ascii").splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def _reset_peak() -> bool:
    """Set VmHWM to the resident memory now (Linux's ``/proc/self/clear_refs``, value 5), so
    that the peak then read is what came after; False where the system does not offer it."""
    try:
        Path("/proc/self/clear_refs").write_text("5", encoding="ascii")
    except OSError:
        return False
    return True


@settings(max_examples=1, deadline=None, derandomize=True, database=None)
@given(st.text(min_size=1), st.binary(min_size=1))
def _warm_strategies(text: str, data: bytes) -> None:
    """One draw of text and bytes: Hypothesis builds its table of unicode characters on the
    first text it draws in a checkout (about 190 MiB for a moment, kept in ``.hypothesis/``
    for later runs), which is Hypothesis's memory, not the inputs'."""


def main() -> int:
    """Each property once on a trivial input first (whatever loading or compiling the parser
    and the sources need happens there, and Hypothesis's own tables: `_warm_strategies`), then
    the peak is reset and every property runs: the reported ``input_mib`` is what the inputs
    themselves took above that base."""
    _warm_strategies()
    check(b'{"id": 0, "x": 0, "y": 0, "theta": 0}', "warm-up")
    through_the_sources.hypothesis.inner_test([b'{"id": 0, "x": 0, "y": 0, "theta": 0}'])
    tried.pop("warm-up", None)
    tried.pop("sources", None)
    base = _rss_mib()
    reset = _reset_peak()
    for prop in (random_bytes, random_json, nested_json, well_formed, through_the_sources):
        prop()
    peak = _peak_mib()
    print(json.dumps({"tried": tried, "tracebacks": failures[:5], "failures": len(failures),
                      "peak_mib": round(peak, 1), "base_mib": round(base, 1),
                      "input_mib": round(peak - base, 1) if reset else None}))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
