"""formctl's MCAP record reading (`formctl.experiments.recording.mcap_read`) gives what mcap's own
reader gives: every message's channel, sequence, log and publish time and data, byte for byte,
in file order, chunked or not; and `BoundedFile` keeps its position through reads and seeks."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("mcap")  # the interop extra: pip install 'formctl[interop]'

from mcap.reader import make_reader  # noqa: E402
from mcap.records import Message  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402

from formctl.errors import InputError  # noqa: E402
from formctl.experiments.recording.bounded import BoundedFile  # noqa: E402
from formctl.experiments.recording.mcap_read import mcap_records  # noqa: E402


def _write(path: Path, compression: CompressionType, chunk_size: int) -> None:
    """Two channels of messages with every field varied: data empty to 3 kB, sequence and
    times up to their widths (32 and 64 bits), publish time apart from log time."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=compression)
        w.start()
        schema = w.register_schema("s", "jsonschema", b"{}")
        channels = [w.register_channel(f"/c{i}", "json", schema) for i in range(2)]
        for k in range(300):
            w.add_message(
                channels[k % 2],
                log_time=(2**64 - 1) if k == 299 else 10**9 * k + 7,
                data=bytes(range(256)) * (k % 13) if k % 5 else b"",
                publish_time=10**9 * k + 3,
                sequence=(2**32 - 1) if k == 298 else k,
            )
        w.finish()


@pytest.mark.parametrize(
    "compression, chunk_size",
    [(CompressionType.ZSTD, 4096), (CompressionType.LZ4, 1 << 20), (CompressionType.NONE, 512)],
    ids=["zstd", "lz4", "none"],
)
def test_every_message_is_read_as_mcap_reads_it(tmp_path, compression, chunk_size):
    path = tmp_path / "m.mcap"
    _write(path, compression, chunk_size)
    with open(path, "rb") as f:
        want = [
            (m.channel_id, m.sequence, m.log_time, m.publish_time, bytes(m.data))
            for _, _, m in make_reader(f).iter_messages(log_time_order=False)
        ]
    got = [
        (r.channel_id, r.sequence, r.log_time, r.publish_time, bytes(r.data))
        for r in mcap_records(path)
        if isinstance(r, Message)
    ]
    assert len(want) == 300
    assert got == want


def test_a_bounded_file_keeps_its_position_through_reads_and_seeks(tmp_path):
    path = tmp_path / "b.bin"
    path.write_bytes(bytes(range(100)))
    with open(path, "rb") as raw:
        raw.seek(10)
        f = BoundedFile(raw, str(path))
        assert f.tell() == 10 and f.read(5) == bytes(range(10, 15)) and f.tell() == 15
        assert f.seek(20, 1) == 35 and f.read(2) == bytes([35, 36])
        assert f.seek(98) == 98 and f.read() == bytes([98, 99]) and f.tell() == 100
        with pytest.raises(
            InputError, match="at byte 3: a record declares 98 bytes, the file has 97"
        ):
            f.seek(3)
            f.read(98)
        assert f.tell() == 3 and raw.tell() == 3
