"""The recording readers of `formctl evaluate` on hostile files: compression bombs in MCAP and
ROS 1 bags (zstd, lz4, bz2), chunks that lie about their size, a JSON line of 200,000 keys,
huge and wide tables. Each ends in one line naming the file and the limit, exit 2, with a peak
resident memory under 200 MB and under 5 s of CPU, in a child process under a 3 GB address
space (`formctl.experiments.recording.limits`, docs/how-to/evaluate.md).

200 MB: the interpreter with numpy, pydantic and the scenario is about 60 MB, pandas 100 MB
more; one chunk at the limit is 32 MiB, decompressed once and parsed in place. A reader that
trusts a declared size or decompresses a bomb to its end needs gigabytes (1 GiB of zeros is
32 KB of zstd and 112 bytes of bz2) and, under the 3 GB limit, dies of a MemoryError.

The valid recordings (ROS 2 PoseStamped in zstd and lz4 MCAP, ROS 1 bags uncompressed, bz2
and lz4, a rosbag2 folder) must still be read: the limits cost nothing on real data (a pose
MCAP decompresses 5× its size on disk, the limit is 100×).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

pytest.importorskip("mcap")  # the interop extra: pip install 'formctl[interop]'

import zstandard  # noqa: E402
from mcap.data_stream import RecordBuilder  # noqa: E402
from mcap.records import Schema  # noqa: E402

from formctl.experiments.recording import read_recording  # noqa: E402
from formctl.experiments.recording.limits import MAX_CHUNK_BYTES
from tests.experiments import recording_files as rf

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "formctl" / "scenarios" / "column3.yaml"
G, M = 2**30, 2**20
ADDRESS_SPACE = 3 * G
PEAK_RSS = 200 * M
CPU_S = 5.0


def _sparse_csv(p: Path) -> None:
    with open(p, "wb") as f:
        f.write(b"t,robot,x,y\n")
        f.truncate(2 * G)


def _long_line(p: Path) -> None:
    p.write_bytes(b"t,robot,x,y\n0,0,0," + b"1" * (100 * M) + b"\n")


def _wide_names(p: Path) -> None:
    name = b"r" * 60_000
    p.write_bytes(
        b"t,robot,x,y\n" + b"".join(b"%a,%s,0,0\n" % (k / 100, name) for k in range(1500))
    )


def _rows(p: Path) -> None:
    p.write_bytes(b"t,robot,x,y\n" + b"0,0,0,0\n" * 4_000_001)


def _json_keys(p: Path) -> None:
    keys = {f"k{i}": 0 for i in range(200_000)}
    p.write_text(json.dumps({"t": 0, "robot": 0, "x": 0, "y": 0, **keys}) + "\n")


def _json_rows(p: Path) -> None:
    p.write_bytes(b'{"t": 0, "robot": 0, "x": 0, "y": 0}\n' * 4_000_001)


def _json_nest(p: Path) -> None:
    p.write_text("[" * 60_000 + "\n")


def _schema_chunks(chunks: int, n: int, size: int) -> list[tuple[bytes, str, int]]:
    """Chunks of n schemas of ``size`` bytes each, zstd (ids distinct: 16 bits), each schema
    compressed as it is made (the test never holds a chunk uncompressed)."""
    out = []
    for c in range(chunks):
        z = zstandard.ZstdCompressor(level=3).compressobj()
        parts, length = [], 0
        for k in range(n):
            b = RecordBuilder()
            Schema(id=1 + c * n + k, name="bulk", encoding="x", data=bytes(size)).write(b)
            record = b.end()
            length += len(record)
            parts.append(z.compress(record))
        out.append((b"".join(parts) + z.flush(), "zstd", length))
    return out


def _laughs(p: Path) -> None:
    """A rosbag2 whose topics list is 9^8 copies of one topic, by YAML aliases (2 KB)."""
    rf.pose_rosbag2(p, ticks=5)
    meta = p / "metadata.yaml"
    lines = ["a0: &a0 [1]"] + [f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]"
                               for i in range(1, 9)]  # fmt: skip
    text = meta.read_text().replace(
        "  topics_with_message_count:", "  topics_with_message_count: *a8\n  unused:"
    )
    meta.write_text("\n".join(lines) + "\n" + text)


def _zeros(n: int, how: str) -> bytes:
    return rf.zeros_compressed(n, how)


#: name → (file name, builder, a fragment of the one line)
BOMBS: dict[str, tuple[str, Callable[[Path], object], str]] = {
    "zstd MCAP declaring 1 GiB": (
        "z.mcap",
        lambda p: rf.mcap_file(p, [(_zeros(G, "zstd"), "zstd", G)]),
        "declares 1,073,741,824 uncompressed bytes, more than the limit 33,554,432",
    ),
    "zstd MCAP declaring 1 MiB, holding 1 GiB": (
        "z.mcap",
        lambda p: rf.mcap_file(p, [(_zeros(G, "zstd"), "zstd", M)]),
        "declares 1,048,576 bytes but decompresses to more bytes",
    ),
    "zstd MCAP of 40 honest 32 MiB chunks": (
        "z.mcap",
        lambda p: rf.mcap_file(
            p, [(_zeros(MAX_CHUNK_BYTES, "zstd"), "zstd", MAX_CHUNK_BYTES)] * 40
        ),
        "chunk 1: a chunk holds a record of opcode 0x00",
    ),
    "lz4 MCAP declaring 1 MiB, holding 1 GiB": (
        "l.mcap",
        lambda p: rf.mcap_file(p, [(_zeros(G, "lz4"), "lz4", M)]),
        "declares 1,048,576 bytes but decompresses to more bytes",
    ),
    "MCAP of 900 MiB of schemas after 10 MB of attachment": (
        "s.mcap",
        lambda p: rf.mcap_file(p, _schema_chunks(30, 60, 2**19), rf.attachment(10 * M)),
        "no source named for each of robots 0…2",  # read to its end, nothing kept
    ),
    "MCAP record declaring 2^62 bytes": (
        "r.mcap",
        lambda p: p.write_bytes(
            rf.MCAP_MAGIC + b"\x06" + (2**62).to_bytes(8, "little") + b"x" * 64
        ),
        "record has length 4611686018427387904 that exceeds limit 81",
    ),
    "bz2 bag declaring 4 GiB": (
        "b.bag",
        lambda p: rf.bag1_file(p, [(_zeros(G // 8, "bz2"), "bz2", 2**32 - 1)]),
        "declares 4,294,967,295 uncompressed bytes, more than the limit 33,554,432",
    ),
    "bz2 bag declaring 1 MiB, holding 128 MiB": (
        "b.bag",
        lambda p: rf.bag1_file(p, [(_zeros(G // 8, "bz2"), "bz2", M)]),
        "declares 1,048,576 bytes but decompresses to more bytes",
    ),
    "bz2 bag of 40 honest 32 MiB chunks": (
        "b.bag",
        lambda p: rf.bag1_file(p, [(_zeros(MAX_CHUNK_BYTES, "bz2"), "bz2", MAX_CHUNK_BYTES)] * 40),
        "decompresses to more than 33,554,432 bytes",
    ),
    "lz4 bag of 40 honest 32 MiB chunks": (
        "l.bag",
        lambda p: rf.bag1_file(p, [(_zeros(MAX_CHUNK_BYTES, "lz4"), "lz4", MAX_CHUNK_BYTES)] * 40),
        "decompresses to more than 553,",
    ),
    "rosbag2 metadata of 9^8 aliases": ("l.rosbag2", _laughs, "uses YAML aliases"),
    "JSON line of 200,000 keys": ("k.jsonl", _json_keys, "line 1: longer than 65,536 bytes"),
    "JSON lines of 4,000,001 poses": ("r.jsonl", _json_rows, "more than 4,000,000 rows"),
    "JSON line nested 60,000 deep": ("n.jsonl", _json_nest, "line 1: nested too deep"),
    "CSV of 2 GiB": ("s.csv", _sparse_csv, "2,147,483,648 bytes, more than the limit"),
    "CSV line of 100 MiB": ("l.csv", _long_line, "line 2: longer than 65,536 bytes"),
    "CSV of 4,000,001 rows": ("r.csv", _rows, "more than 4,000,000 rows"),
    "CSV of 1500 robot names of 60 KB": ("w.csv", _wide_names, "a source name longer than 256"),
}


#: The launcher of the children, under RLIMIT_AS: it loads what every `formctl evaluate` loads
#: before it reads a recording (the CLI, numpy, pydantic, the scenario model, the readers'
#: package), then, for each request on stdin (JSON: the file for the child's figures, the file
#: for its stderr, formctl's arguments), forks a child that runs ``formctl`` as ``python -m
#: formctl`` does (stdin and stdout /dev/null) and answers with one JSON line: the child's exit
#: code, and what a process started afresh for it would have taken. CPU: the launcher's own up
#: to its first fork (interpreter and imports) plus the child's (wait4). Peak resident memory:
#: the launcher's resident memory at the fork plus what the child added to its own (``VmHWM``
#: at its exit less ``VmRSS`` at its start: a forked child counts only part of the launcher's
#: resident pages as its own), or the launcher's own peak if that is higher.
LAUNCHER = f"""
import atexit, json, os, re, resource, runpy, sys
resource.setrlimit(resource.RLIMIT_AS, ({ADDRESS_SPACE}, {ADDRESS_SPACE}))
if "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # as formctl.cli.main sets it, before numpy
import formctl.cli, formctl.cli.export, formctl.experiments.evaluate, formctl.results.label


def kb(field):
    return int(re.search(field + r":\\s*(\\d+)", open("/proc/self/status").read()).group(1))


own = resource.getrusage(resource.RUSAGE_SELF)
started = own.ru_utime + own.ru_stime
for line in sys.stdin:
    figures, err, *args = json.loads(line)
    rss, hwm = kb("VmRSS"), kb("VmHWM")
    pid = os.fork()
    if pid == 0:
        base = kb("VmRSS")
        atexit.register(lambda: open(figures, "w").write(str(kb("VmHWM") - base)))
        os.dup2(os.open(os.devnull, os.O_RDWR), 0)
        os.dup2(0, 1)
        os.dup2(os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), 2)
        sys.argv = ["formctl", *args]
        runpy.run_module("formctl", run_name="__main__")
        sys.exit(0)
    _, status, usage = os.wait4(pid, 0)
    grown = int(open(figures).read()) if os.path.exists(figures) else None
    peak = None if grown is None else 1024 * max(hwm, rss + grown)
    cpu = started + usage.ru_utime + usage.ru_stime
    print(json.dumps([os.waitstatus_to_exitcode(status), cpu, peak]), flush=True)
"""


class Launcher:
    """`LAUNCHER` in a process of its own, for the module's tests."""

    def __init__(self, tmp: Path):
        self.log = tmp / "launcher.stderr"
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", LAUNCHER], env=env, text=True,
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log,
            )  # fmt: skip

    def evaluate(self, rec: Path, out: Path) -> tuple[int, str, float, float, int]:
        """(exit code, stderr, wall [s], CPU [s], peak RSS [bytes]) of ``formctl evaluate rec``
        in a child of its own."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        figures, err = out.with_name(out.name + ".hwm"), out.with_name(out.name + ".stderr")
        args = ["evaluate", str(rec), "--scenario", str(SCENARIO), "--no-plots", "--out", str(out)]
        t = time.perf_counter()
        self.proc.stdin.write(json.dumps([str(figures), str(err), *args]) + "\n")
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline()
        wall = time.perf_counter() - t
        assert answer, f"the launcher ended: {self.log.read_text()[-3000:]}"
        code, cpu, peak = json.loads(answer)
        return code, err.read_text(), wall, cpu, peak

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(60)


@pytest.fixture(scope="module")
def launcher(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Launcher]:
    running = Launcher(tmp_path_factory.mktemp("launcher"))
    try:
        yield running
    finally:
        running.close()


@pytest.mark.parametrize("name", list(BOMBS))
def test_a_hostile_recording_is_one_line_in_bounded_memory_and_time(name, tmp_path, launcher):
    file, build, says = BOMBS[name]
    rec = tmp_path / file
    build(rec)
    code, stderr, wall, cpu, rss = launcher.evaluate(rec, tmp_path / "out")
    assert rss is not None, f"the child left no figures (exit {code}): {stderr}"
    print(f"\n{name}: {rec.stat().st_size:,} B, {wall:.2f} s wall, {cpu:.2f} s CPU, "
          f"{rss / M:.0f} MB peak RSS")  # fmt: skip
    assert code == 2, stderr
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr, stderr
    assert str(rec) in stderr and says in stderr, stderr
    assert rss < PEAK_RSS, f"{rss / M:.0f} MB"
    assert cpu < CPU_S, f"{cpu:.2f} s"
    assert not (tmp_path / "out").exists()  # nothing written for a refused recording


MAPPING = {f"/robot{i}/pose": i for i in range(3)}


@pytest.mark.parametrize(
    "name, build",
    [
        ("zstd.mcap", lambda p: rf.pose_mcap(p, compression="zstd")),
        ("lz4.mcap", lambda p: rf.pose_mcap(p, compression="lz4")),
        ("plain.bag", lambda p: rf.pose_bag1(p, compression="none")),
        ("bz2.bag", lambda p: rf.pose_bag1(p, compression="bz2")),
        ("lz4.bag", lambda p: rf.pose_bag1(p, compression="lz4")),
        ("poses.rosbag2", rf.pose_rosbag2),
    ],
)
def test_valid_recordings_are_read_whole(name, build, tmp_path):
    rec = tmp_path / name
    build(rec)
    tracks = read_recording(rec, MAPPING, 3).tracks
    for i in range(3):
        t, x, y, psi = tracks[i]
        k = range(200)
        want = [rf.track(i, j) for j in k]
        assert len(t) == 200
        assert t == pytest.approx([w[0] for w in want], abs=1e-9)  # ns stamps
        assert x == pytest.approx([w[1] for w in want], abs=1e-12)
        assert y == pytest.approx([0.0] * 200, abs=1e-12)
        assert psi == pytest.approx([0.0] * 200, abs=1e-12)
