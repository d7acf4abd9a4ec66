"""What a recording may hold: every reader of `formctl.experiments.recording` checks a declared
size against these before it allocates, and an actual size while it decompresses, so a hostile
file (a compression bomb, a record declaring 2^63 bytes, a JSON line of 200,000 keys) ends in one
line (`InputError`, exit 2) within a bounded memory, never in a MemoryError or a swap storm.

Each bound is far above what a pose recording needs; docs/how-to/evaluate.md lists them with these
reasons.
"""

from __future__ import annotations

from formctl.scenario.base import MAX_COORD_M

#: Uncompressed bytes of one MCAP chunk or ROS 1 bag chunk: 32 MiB, 8× the largest default
#: chunk of the writers (rosbag2's MCAP plugin 4 MiB, mcap 1 MiB, ROS 1 768 KiB).
MAX_CHUNK_BYTES = 32 * 2**20
#: Bytes of one message (one pose message is about 100 bytes, a TF message of 100 frames 10 KB).
MAX_MESSAGE_BYTES = 2**20
#: Bytes of one top-level record of an MCAP file or ROS 1 bag: a chunk with its header.
MAX_RECORD_BYTES = MAX_CHUNK_BYTES + 2**20
#: Everything a recording decompresses to, as a multiple of its size on disk (floor:
#: `MAX_CHUNK_BYTES`): zstd and lz4 reach 5–20× on pose messages, a bomb 250× (lz4) to
#: 30,000× (zstd) and more.
MAX_RATIO = 100
#: Poses of all robots together: 4 million (10 robots at 100 Hz for 66 min); 32 bytes each.
MAX_POSES = 4_000_000
#: Commands of all robots together (`formctl identify`): as many as poses.
MAX_COMMANDS = MAX_POSES
#: Largest |v| [m/s], |ω| [rad/s] of a command: a robot's are a few m/s or tens of rad/s.
MAX_COMMAND = 1e3
#: Distinct pose sources (topics, TF child frames, table robots).
MAX_SOURCES = 10_000
#: Characters of a source name (a topic, a frame, a table's robot value).
MAX_NAME = 256
#: Bytes of one line of a CSV or JSON lines file.
MAX_LINE_BYTES = 64 * 2**10
#: Keys of one JSON lines object (t, robot, x, y, psi, variant and a few more).
MAX_KEYS = 64
#: Bytes of a CSV or JSON lines file: 1 GiB (4 million rows of formctl's own timeseries.csv).
MAX_TABLE_BYTES = 2**30
#: Bytes of a rosbag2 ``metadata.yaml``.
MAX_METADATA_BYTES = 2**20
#: Largest |t| of a pose [s]: 10^11 s, thirty times the Unix time of today.
MAX_TIME_S = 1e11
#: Largest |x|, |y| of a valid pose [m]: `formctl.scenario.base.MAX_COORD_M`; a pose farther
#: away is counted as no pose (a tracker's glitch), like NaN.
MAX_COORD = MAX_COORD_M


def decompressed_budget(compressed_bytes: int) -> int:
    """Bytes a recording of ``compressed_bytes`` on disk may decompress to in total."""
    return max(MAX_CHUNK_BYTES, MAX_RATIO * compressed_bytes)
