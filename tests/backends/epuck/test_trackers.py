"""Tracker pose sources: UDP, file and stdin JSON messages that never crash, and --poses specs."""

from __future__ import annotations

import json
import os
import socket
import time

import numpy as np
import pytest

from formctl.backends.epuck.poses import OdometrySource
from formctl.backends.epuck.trackers import (
    MAX_MESSAGE,
    FileSource,
    StreamSource,
    UdpSource,
    open_pose_source,
    parse_message,
    parse_pose_spec,
)
from formctl.errors import InputError

R, L = 0.0205, 0.053

# ----------------------------------------------------------------------------------------------
# Messages


def test_parse_single_and_batch_messages():
    one = b'{"t": 1718000000.123, "id": 3, "x": 0.412, "y": -0.075, "theta": 1.571}'
    assert parse_message(one) == [(3, 1718000000.123, 0.412, -0.075, 1.571)]
    batch = json.dumps(
        {
            "t": 5.0,
            "robots": [
                {"id": 1, "x": 0, "y": 1, "theta": 0},
                {"id": 2, "x": 2, "y": 3, "theta": 1, "t": 6.0},
            ],
        }
    )
    assert parse_message(batch.encode()) == [(1, 5.0, 0.0, 1.0, 0.0), (2, 6.0, 2.0, 3.0, 1.0)]


@pytest.mark.parametrize(
    "bad",
    [
        b"not json",
        b"[1, 2]",
        b'{"id": 1, "x": 0, "y": 0}',
        b'{"id": "1", "x": 0, "y": 0, "theta": 0}',
        b'{"id": true, "x": 0, "y": 0, "theta": 0}',
        b'{"id": 1, "x": NaN, "y": 0, "theta": 0}',
        b'{"id": 1, "x": "0", "y": 0, "theta": 0}',
        b'{"robots": []}',
        b'{"robots": [1]}',
        b'{"id": 1, "x": 1e999, "y": 0, "theta": 0}',
        b"\xff\xfe",
    ],
)
def test_malformed_messages_raise_value_errors(bad):
    with pytest.raises((ValueError, KeyError, TypeError)):
        parse_message(bad)


# ----------------------------------------------------------------------------------------------
# UDP


def _drain(src, now, messages):
    """Read until ``messages`` datagrams were taken in (loopback delivers at once)."""
    for _ in range(200):
        r = src.read(now)
        if src.stats.received >= messages:
            return r
        time.sleep(0.005)
    raise AssertionError(f"datagrams did not arrive: {src.stats}")


@pytest.fixture
def udp():
    src = UdpSource(None, 0, ids=[3, 7], stale_after=0.3)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield (
        src,
        lambda obj: tx.sendto(
            obj if isinstance(obj, bytes) else json.dumps(obj).encode(), src.address
        ),
    )
    tx.close()
    src.close()


def test_udp_listens_on_loopback_unless_told_otherwise(udp):
    src, _ = udp
    assert src.address[0] == "127.0.0.1"
    assert parse_pose_spec("udp://:5005").host is None
    assert parse_pose_spec("udp://0.0.0.0:5005").host == "0.0.0.0"


def test_udp_single_and_batch_poses_map_to_robots_by_tracker_id(udp):
    src, send = udp
    send({"t": 1.0, "id": 7, "x": 0.5, "y": -0.1, "theta": 0.2})
    r = _drain(src, 100.0, 1)
    assert r.fresh.tolist() == [False, True]
    assert r.poses[1] == pytest.approx([0.5, -0.1, 0.2])
    assert np.isnan(r.poses[0]).all()
    send(
        {
            "t": 2.0,
            "robots": [
                {"id": 3, "x": 1, "y": 2, "theta": 3},
                {"id": 7, "x": 4, "y": 5, "theta": 6},
            ],
        }
    )
    r = _drain(src, 100.1, 2)
    assert r.fresh.all()
    assert r.poses == pytest.approx(np.array([[1, 2, 3], [4, 5, 6]], float))
    # stale 0.3 s after reception
    assert src.read(100.1 + 0.29).fresh.all()
    assert not src.read(100.1 + 0.31).fresh.any()


def test_udp_counts_and_ignores_what_it_cannot_use(udp):
    src, send = udp
    send(b"garbage")
    send({"id": 99, "x": 0, "y": 0, "theta": 0})  # unknown id
    send(b'{"id": 3, "x": 0, "y": 0, "theta": 0, "pad": "' + b"x" * MAX_MESSAGE + b'"}')
    send({"t": 10.0, "id": 3, "x": 1, "y": 1, "theta": 1})
    send({"t": 9.0, "id": 3, "x": 2, "y": 2, "theta": 2})  # older than the one we have
    rng = np.random.default_rng(0)
    for _ in range(50):
        send(rng.integers(0, 256, int(rng.integers(1, 300))).astype(np.uint8).tobytes())
    r = _drain(src, 50.0, 55)
    st = src.stats
    assert (st.unknown_id, st.oversized, st.out_of_order, st.accepted) == (1, 1, 1, 1)
    assert st.malformed == 51
    assert r.poses[0] == pytest.approx([1, 1, 1])


def test_udp_allow_list_rejects_other_senders():
    src = UdpSource(None, 0, ids=[0], allow=["127.0.0.2"])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tx.sendto(b'{"id": 0, "x": 0, "y": 0, "theta": 0}', src.address)  # from 127.0.0.1
        for _ in range(200):
            src.read(1.0)
            if src.stats.received:
                break
            time.sleep(0.005)
        assert src.stats.rejected_sender == 1 and src.stats.accepted == 0
    finally:
        tx.close()
        src.close()


def test_pose_spec_errors_are_input_errors():
    for bad in (
        "udp://host",
        "udp://:99999",
        "tcp://x:1",
        "file:",
        "udp://:5005?foo=1",
        "odometry",
    ):
        with pytest.raises(InputError):
            parse_pose_spec(bad)
    assert parse_pose_spec("udp://:5005?allow=10.0.0.7,10.0.0.8").allow == ["10.0.0.7", "10.0.0.8"]


# ----------------------------------------------------------------------------------------------
# File and stdin


def test_file_replays_at_the_pace_of_t(tmp_path):
    path = tmp_path / "poses.jsonl"
    lines = [
        {"t": 1000.0 + 0.1 * k, "id": 0, "x": 0.01 * k, "y": 0.0, "theta": 0.0} for k in range(5)
    ]
    path.write_text(
        "\n".join(json.dumps(x) for x in lines[:2])
        + "\nnot json\n"
        + "\n".join(json.dumps(x) for x in lines[2:])
        + "\n"
    )
    src = FileSource(str(path), ids=[0])
    src.start(50.0)
    assert src.read(50.0).poses[0, 0] == pytest.approx(0.0)
    assert src.read(50.15).poses[0, 0] == pytest.approx(0.01)
    assert src.read(50.45).poses[0, 0] == pytest.approx(0.04)
    assert src.stats.malformed == 1 and src.stats.accepted == 5
    assert not src.read(50.45 + 0.31).fresh[0]  # the file ended: the pose goes stale
    src.close()


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="file:"):
        FileSource(str(tmp_path / "nope.jsonl"), ids=[0])


def test_stdin_lines_as_they_come():
    r, w = os.pipe()
    try:
        src = StreamSource(r, ids=[0, 1])
        assert not src.read(1.0).fresh.any()
        os.write(w, b'{"id": 1, "x": 1, "y": 2, "theta": 3}\n{"id": 0, "x": 4, "y": 5,')
        out = src.read(2.0)
        assert out.fresh.tolist() == [False, True]
        os.write(w, b' "theta": 6}\n')
        assert src.read(2.1).poses[0] == pytest.approx([4, 5, 6])
        os.close(w)
        w = -1
        src.read(2.2)
        assert src.eof and src.stats.accepted == 2
    finally:
        os.close(r)
        if w >= 0:
            os.close(w)


def test_open_pose_source_builds_each_kind(tmp_path):
    geo = dict(initial=[(0, 0, 0)], wheel_radius=[R], axle=[L], steps_per_rev=[1000], ids=[0])
    assert isinstance(open_pose_source("odom", **geo), OdometrySource)
    src = open_pose_source("udp://127.0.0.1:0", **geo)
    assert isinstance(src, UdpSource)
    src.close()
    (tmp_path / "p.jsonl").write_text("")
    src = open_pose_source(f"file:{tmp_path / 'p.jsonl'}", **geo)
    assert isinstance(src, FileSource)
    src.close()


# ----------------------------------------------------------------------------------------------
# Pose sanity: what parses can still be a lie


WALL = 1_718_000_000.0


def _sane_udp(**kw):
    from formctl.backends.epuck.sanity import PoseSanity

    sanity = PoseSanity(clock=lambda: WALL, top_speed=(0.13,), **kw)
    src = UdpSource(None, 0, ids=[0], stale_after=0.3, sanity=sanity)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    return src, lambda obj: tx.sendto(json.dumps(obj).encode(), src.address), tx


def test_a_far_future_datagram_140_m_away_is_rejected_and_genuine_poses_go_on():
    src, send, tx = _sane_udp()
    try:
        send({"t": WALL, "id": 0, "x": 0.0, "y": 0.0, "theta": 0.0})
        _drain(src, 10.0, 1)
        send({"t": WALL + 1e6, "id": 0, "x": 140.0, "y": 0.0, "theta": 0.0})  # the issue's
        send({"t": WALL + 1e6, "id": 0, "x": 0.001, "y": 0.0, "theta": 0.0})  # near, future
        send({"t": WALL + 0.05, "id": 0, "x": 140.0, "y": 0.0, "theta": 0.0})  # outside
        send({"t": WALL + 0.05, "id": 0, "x": 1.0, "y": 0.0, "theta": 0.0})  # 1 m in 50 ms
        send({"t": WALL + 0.05, "id": 0, "x": 0.004, "y": 0.0, "theta": 0.0})  # genuine
        r = _drain(src, 10.05, 6)
        st = src.stats
        assert (st.bad_time, st.outside_arena, st.too_fast, st.out_of_order) == (2, 1, 1, 0)
        assert st.accepted == 2 and r.poses[0, 0] == pytest.approx(0.004) and r.fresh[0]
    finally:
        tx.close()
        src.close()


def test_a_robot_may_move_as_far_as_its_wheels_take_it():
    # 0.13 m/s × 2 (margin) × 1 s + 0.05 m slack = 0.31 m in one second
    src, send, tx = _sane_udp()
    try:
        send({"t": WALL, "id": 0, "x": 0.0, "y": 0.0, "theta": 0.0})
        _drain(src, 10.0, 1)
        send({"t": WALL + 0.5, "id": 0, "x": 0.30, "y": 0.0, "theta": 0.0})
        _drain(src, 11.0, 2)
        send({"t": WALL + 0.6, "id": 0, "x": 0.30 + 0.32, "y": 0.0, "theta": 0.0})
        _drain(src, 12.0, 3)
        assert (src.stats.accepted, src.stats.too_fast) == (2, 1)
    finally:
        tx.close()
        src.close()


def test_the_arena_and_window_come_from_the_drive_section():
    from formctl.backends.epuck.sanity import PoseSanity
    from formctl.scenario import DriveConfig

    s = PoseSanity.of(DriveConfig(arena=(-1, 1, -2, 2), clock_window=0.5), [0.1, 0.2])
    assert s.inside(1.0, -2.0) and not s.inside(1.01, 0.0) and s.top_speed == (0.1, 0.2)
    assert s.stamp_ok(None, 5.0) and s.stamp_ok(5.4, 5.0) and not s.stamp_ok(5.6, 5.0)
    with pytest.raises(ValueError, match="xmin < xmax"):
        DriveConfig(arena=(1, -1, 0, 1))


def test_a_file_line_of_deeply_nested_json_is_one_malformed_line(tmp_path):
    from formctl.backends.epuck.sanity import PoseSanity

    path = tmp_path / "poses.jsonl"
    good = [json.dumps({"t": 0.1 * k, "id": 0, "x": 0.0, "y": 0.0, "theta": 0.0}) for k in range(4)]
    nested = "[" * 8000 + "]" * 8000  # RecursionError in json.loads
    obj_nested = '{"t": 0.15, "id": 0, "x": ' + "{" * 100 + "}" * 100 + "}"
    jump = json.dumps({"t": 1e6, "id": 0, "x": 0.0, "y": 0.0, "theta": 0.0})  # clock jump
    path.write_text("\n".join([good[0], good[1], nested, obj_nested, jump, *good[2:]]) + "\n")
    src = FileSource(str(path), ids=[0], sanity=PoseSanity())
    src.start(50.0)
    src.read(50.0)
    r = src.read(50.5)  # the jumping line did not hold the replay back
    st = src.stats
    assert (st.malformed, st.bad_time, st.accepted) == (2, 1, 4) and r.fresh[0]
    src.close()


@pytest.mark.realtime
def test_poses_that_arrived_while_suspended_are_forgotten():
    src, send, tx = _sane_udp()
    try:
        send({"t": WALL, "id": 0, "x": 0.0, "y": 0.0, "theta": 0.0})
        assert _drain(src, 10.0, 1).fresh[0]
        send({"t": WALL, "id": 0, "x": 0.0, "y": 0.0, "theta": 0.0})
        time.sleep(0.05)
        src.forget(10.0, 20.0)
        assert not src.read(20.0).fresh[0]
        assert src.stats.discarded == 1 and src.stats.accepted == 1
    finally:
        tx.close()
        src.close()


def test_a_number_too_large_for_a_float_is_malformed_not_a_crash(udp):
    # found while fuzzing: json gives a Python int, and float() of it raised OverflowError
    src, send = udp
    send(b'{"id": 3, "x": 1' + b"0" * 400 + b', "y": 0, "theta": 0}')
    _drain(src, 1.0, 1)
    assert src.stats.malformed == 1 and src.stats.accepted == 0
