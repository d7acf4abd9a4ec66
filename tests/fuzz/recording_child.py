"""The property tests of `test_recordings`, run in a child process under RLIMIT_AS.

Each property writes a generated recording and reads it as `formctl evaluate` does
(`formctl.experiments.recording.read_recording`, then the scenario clock and the coverage of
`formctl.experiments.evaluate`): valid MCAP files (zstd, lz4, uncompressed), ROS 1 bags (bz2,
lz4, uncompressed) and a rosbag2 folder with bytes overwritten, inserted or cut anywhere;
MCAP files assembled from chunks of any declared size and compression; rosbag2 metadata of any
YAML; JSON lines and CSV tables of generated cells, commands among them. Each is read a second
time as `formctl identify` reads it (`formctl.identify.external.read_external`: the commands
too). Each read ends in tracks or a `FormctlError` of one-line problems; anything else (a
traceback) is a failure. Prints one JSON line of figures: inputs tried per property, the
failures, the peak resident memory (``VmHWM``).
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from formctl.errors import FormctlError  # noqa: E402
from formctl.experiments.evaluate import coverage, on_clock  # noqa: E402
from formctl.experiments.recording import read_recording  # noqa: E402
from formctl.identify.external import read_external  # noqa: E402
from formctl.scenario import load_scenario  # noqa: E402
from tests.experiments import recording_files as rf  # noqa: E402

EXAMPLES = int(sys.argv[1]) if len(sys.argv) > 1 else 100
DEBUG = len(sys.argv) > 2  # each problem on stderr
SCENARIO = load_scenario(
    ROOT / "formctl" / "scenarios" / "column3.yaml", ["time.duration=2", "time.settle=1"]
)
MAPPING = {f"/robot{i}/pose": i for i in range(3)}
WORK = Path(tempfile.mkdtemp(prefix="formctl-fuzz-rec-"))

tried: dict[str, int] = {}
outcomes: dict[str, int] = {"tracks": 0, "errors": 0}
failures: list[str] = []


def attempt(name: str, path: Path, mapping: dict[str, int] | None, shown: Any) -> None:
    tried[name] = tried.get(name, 0) + 1
    for commands in (False, True):
        one(name, path, mapping, shown, commands)


def one(name: str, path: Path, mapping: dict[str, int] | None, shown: Any, commands: bool) -> None:
    try:
        if commands:
            read_external(path, SCENARIO, mapping)
        else:
            rec = read_recording(path, mapping, 3)
            t = SCENARIO.time
            clock = on_clock(rec.tracks, t.dt, t.ticks, SCENARIO.evaluate.max_gap_ticks)
            coverage(SCENARIO, clock.known)
        outcomes["tracks"] += 1
    except FormctlError as exc:
        outcomes["errors"] += 1
        if DEBUG:
            print(name, "|", exc.problems[0][-150:], file=sys.stderr)
        if not exc.problems or any("\n" in p or not p.strip() for p in exc.problems):
            failures.append(f"{name}: {shown!r:.300}: not one line per problem: {exc.problems}")
    except Exception:  # noqa: BLE001 - the point: anything else is a failure
        if len(failures) < 20:
            failures.append(f"{name}: {shown!r:.300}\n{traceback.format_exc(limit=-4)}")


SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=list(HealthCheck),
)

SEEDS = WORK / "seeds"
SEEDS.mkdir()
MCAPS = [
    rf.pose_mcap(SEEDS / f"{c}.mcap", ticks=20, compression=c) for c in ("zstd", "lz4", "none")
]
BAGS = [rf.pose_bag1(SEEDS / f"{c}.bag", ticks=20, compression=c) for c in ("bz2", "lz4", "none")]
ROSBAG2 = rf.pose_rosbag2(SEEDS / "seed.rosbag2", ticks=20)
DB = next(ROSBAG2.glob("*.db3"))

#: one edit of a file: (position as a fraction of its size, kind, bytes)
EDITS = st.lists(
    st.tuples(
        st.floats(0, 1),
        st.sampled_from(["overwrite", "insert", "cut", "int"]),
        st.one_of(
            st.binary(min_size=1, max_size=16),
            st.sampled_from([b"\xff" * 8, b"\x00" * 8, (2**62).to_bytes(8, "little")]),
        ),
    ),
    max_size=4,
)


def mutate(data: bytes, edits: list[tuple[float, str, bytes]]) -> bytes:
    for frac, kind, b in edits:
        pos = int(frac * len(data))
        if kind == "overwrite":
            data = data[:pos] + b + data[pos + len(b) :]
        elif kind == "insert":
            data = data[:pos] + b + data[pos:]
        elif kind == "cut":
            data = data[:pos]
        else:  # a length field: 8 little-endian bytes of any value
            field = b[:8].ljust(8, b"\0")
            data = data[:pos] + field + data[pos + 8 :]
    return data


@SETTINGS
@given(st.sampled_from(range(len(MCAPS))), EDITS)
def mcap_mutated(k: int, edits: list[tuple[float, str, bytes]]) -> None:
    p = WORK / "m.mcap"
    p.write_bytes(mutate(MCAPS[k].read_bytes(), edits))
    attempt("mcap mutated", p, MAPPING, (MCAPS[k].name, edits))


COMPRESSIONS = st.sampled_from(["zstd", "lz4", "", "none", "bz2", "gzip", "zstd\x00"])
SIZES = st.one_of(
    st.integers(0, 2**16), st.sampled_from([2**25, 2**25 + 1, 2**32, 2**63, 2**64 - 1])
)


@SETTINGS
@given(st.lists(st.tuples(st.binary(max_size=256), COMPRESSIONS, SIZES, st.booleans()), max_size=4))
def mcap_chunks(chunks: list[tuple[bytes, str, int, bool]]) -> None:
    parts = []
    for data, how, size, honest in chunks:
        if how in ("zstd", "lz4"):
            data, size = rf.compress(data, how), len(data) if honest else size
        parts.append((data, how, size))
    p = WORK / "c.mcap"
    rf.mcap_file(p, parts)
    attempt("mcap chunks", p, MAPPING, chunks)


@SETTINGS
@given(st.sampled_from(range(len(BAGS))), EDITS)
def bag_mutated(k: int, edits: list[tuple[float, str, bytes]]) -> None:
    p = WORK / "b.bag"
    p.write_bytes(mutate(BAGS[k].read_bytes(), edits))
    attempt("bag mutated", p, MAPPING, (BAGS[k].name, edits))


YAML_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(), st.text(max_size=12)
)
YAML_TREES = st.recursive(
    YAML_SCALARS,
    lambda kids: (
        st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=8), kids, max_size=3)
    ),
    max_leaves=12,
)
META_KEYS = ["storage_identifier", "relative_file_paths", "compression_mode", "version",
             "topics_with_message_count", "duration", "message_count", "compression_format",
             "files"]  # fmt: skip


#: A rosbag2 folder read builds rosbags' type store and serializers anew (50–60 ms a read, half
#: the suite's time at one budget for all): half the budget, which reaches the lines and branches
#: of the readers that the whole one reaches (coverage.py, measured).
ROSBAG2_EXAMPLES = max(1, EXAMPLES // 2)


@settings(SETTINGS, max_examples=ROSBAG2_EXAMPLES)
@given(
    st.one_of(
        st.tuples(st.just("meta"), st.dictionaries(st.sampled_from(META_KEYS), YAML_TREES)),
        st.tuples(st.just("db"), EDITS),
        st.tuples(st.just("text"), st.text(max_size=200)),
    )
)
def rosbag2_mutated(case: tuple[str, Any]) -> None:
    import yaml

    p = WORK / "r.rosbag2"
    shutil.rmtree(p, ignore_errors=True)
    shutil.copytree(ROSBAG2, p)
    kind, what = case
    meta = p / "metadata.yaml"
    if kind == "meta":
        doc = yaml.safe_load(meta.read_text())
        doc["rosbag2_bagfile_information"].update(what)
        meta.write_text(yaml.safe_dump(doc))
    elif kind == "db":
        db = p / DB.name
        db.write_bytes(mutate(db.read_bytes(), what))
    else:
        meta.write_text(what)
    attempt("rosbag2 mutated", p, MAPPING, case)


NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.sampled_from([1e308, -1e308, 5e-324, 1e11, 1e12, 0.0]),
)
CELLS = st.one_of(st.none(), st.booleans(), NUMBERS, st.text(max_size=8))
ROW_KEYS = st.sampled_from(["t", "robot", "x", "y", "psi", "v", "omega", "variant", "extra"])


@SETTINGS
@given(
    st.lists(
        st.one_of(
            st.dictionaries(ROW_KEYS, st.one_of(CELLS, YAML_TREES), max_size=7),
            st.fixed_dictionaries(
                {
                    "t": NUMBERS,
                    "robot": st.one_of(st.integers(0, 3), CELLS),
                    "x": NUMBERS,
                    "y": NUMBERS,
                },  # fmt: skip
                optional={
                    "psi": NUMBERS,
                    "v": NUMBERS,
                    "omega": NUMBERS,
                    "variant": st.sampled_from(["a", "b"]),
                },  # fmt: skip
            ),
            YAML_TREES,
        ),
        max_size=12,
    ),
    st.booleans(),
)
def jsonl_generated(rows: list[Any], raw: bool) -> None:
    p = WORK / "r.jsonl"
    text = "".join(json.dumps(r) + "\n" for r in rows)  # NaN, Infinity as Python writes them
    if raw:
        text = text.replace('"', "", 1)
    p.write_text(text)
    attempt("jsonl generated", p, None, text[:300])


CSV_CELLS = st.one_of(
    st.sampled_from(
        [
            "",
            "nan",
            "NaN",
            "inf",
            "-inf",
            "1e308",
            "0",
            "1",
            "2",
            "0.01",
            '"a,b"',
            "robot",
            "t",
            '"',
            "1e999",
            " 1 ",
            "x",
        ]
    ),  # fmt: skip
    st.text(alphabet=st.characters(codec="utf-8"), max_size=6),
)
HEADERS = st.one_of(
    st.just(["t", "robot", "x", "y"]),
    st.just(["t", "variant", "robot", "x", "y", "psi"]),
    st.just(["t", "robot", "x", "y", "psi", "v", "omega"]),
    st.lists(
        st.sampled_from(["t", "robot", "x", "y", "psi", "v", "omega", "variant", "z", ""]),
        max_size=9,
    ),
)


@SETTINGS
@given(HEADERS, st.lists(st.lists(CSV_CELLS, max_size=8), max_size=12), st.booleans())
def csv_generated(header: list[str], rows: list[list[str]], newline: bool) -> None:
    p = WORK / "r.csv"
    text = "\n".join(",".join(r) for r in [header, *rows]) + ("\n" if newline else "")
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    attempt("csv generated", p, None, text[:300])


def peak_rss() -> int:
    """Peak resident memory of this process [bytes] since its exec (``VmHWM``)."""
    status = Path("/proc/self/status").read_text()
    return int(re.search(r"VmHWM:\s*(\d+)", status).group(1)) * 1024  # type: ignore[union-attr]


if __name__ == "__main__":
    try:
        for prop in (mcap_mutated, mcap_chunks, bag_mutated, rosbag2_mutated, jsonl_generated,
                     csv_generated):  # fmt: skip
            prop()
    finally:
        shutil.rmtree(WORK, ignore_errors=True)
    print(json.dumps({"tried": tried, "outcomes": outcomes, "failures": failures,
                      "max_rss_bytes": peak_rss()}))  # fmt: skip
