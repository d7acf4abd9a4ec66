"""The pose key: made once with owner-only permissions, found where every command looks, refused
when someone else could read it; and the signed form of a datagram."""

from __future__ import annotations

import json
import os
import stat

import pytest
from typer.testing import CliRunner

from formctl.backends.epuck.auth import (
    KEY_BYTES,
    KEY_ENV,
    Signer,
    create_key,
    mac_ok,
    resolve_key,
    split_signed,
)
from formctl.cli import app
from formctl.errors import InputError


def test_a_missing_key_file_is_made_once_readable_by_its_owner_only(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "cfg"))
    monkeypatch.delenv(KEY_ENV, raising=False)
    first = resolve_key(None)
    path = tmp_path / "cfg" / "formctl" / "pose.key"
    assert first.created and first.where == str(path) and first.key is not None
    assert len(first.key) == KEY_BYTES
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert path.read_text() == first.key.hex() + "\n"
    again = resolve_key(None)  # the next command finds the same key, and writes nothing
    assert (again.key, again.created) == (first.key, False)
    with pytest.raises(FileExistsError):
        create_key(path)
    assert path.read_text() == first.key.hex() + "\n"
    assert [p.name for p in path.parent.iterdir()] == ["pose.key"]  # no temporary left


def test_a_key_others_can_read_is_refused_in_one_line(tmp_path):
    path = tmp_path / "pose.key"
    path.write_text("ab" * KEY_BYTES + "\n")
    path.chmod(0o644)
    with pytest.raises(InputError) as exc:
        resolve_key(str(path))
    assert exc.value.problems == [
        f"{path}: the pose key is readable by others (mode 0644); chmod 600 {path}"
    ]
    path.chmod(0o600)
    assert resolve_key(str(path)).key == bytes([0xAB] * KEY_BYTES)
    path.write_text("not a key\n")
    with pytest.raises(InputError, match="64 hexadecimal digits"):
        resolve_key(str(path))


def test_the_environment_variable_and_none(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    monkeypatch.setenv(KEY_ENV, "0f" * KEY_BYTES)
    assert resolve_key(None).key == bytes([0x0F] * KEY_BYTES)
    assert resolve_key("none").key is None
    assert not (tmp_path / "formctl").exists()  # neither made a file
    monkeypatch.setenv(KEY_ENV, "0f" * 31)
    with pytest.raises(InputError, match=KEY_ENV):
        resolve_key(None)


def test_drive_refuses_an_exposed_key_before_any_port_opens(tmp_path):
    path = tmp_path / "pose.key"
    path.write_text("ab" * KEY_BYTES + "\n")
    path.chmod(0o640)
    res = CliRunner().invoke(
        app,
        ["drive", "-n", "1", "-p", "socket://127.0.0.1:9", "--poses", "udp://:5005"]
        + ["--pose-key", str(path), "--out", str(tmp_path / "results")],
    )
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines() == [
        f"error: {path}: the pose key is readable by others (mode 0640); chmod 600 {path}"
    ]


def test_a_signed_datagram_names_its_sender_and_counts_up():
    key = os.urandom(KEY_BYTES)
    signer = Signer(key, "camera", seq0=41)
    data = [signer.sign({"t": 1.0, "id": 3, "x": 0.1, "y": 0.2, "theta": 0.0}) for _ in range(2)]
    parts = [split_signed(d) for d in data]
    assert all(p is not None and mac_ok(key, *p) for p in parts)
    msgs = [json.loads(p[1]) for p in parts if p is not None]
    assert [(m["src"], m["seq"]) for m in msgs] == [("camera", 42), ("camera", 43)]
    mac, payload = parts[0]  # type: ignore[misc]
    assert not mac_ok(key, mac, payload.replace(b'"x": 0.1', b'"x": 0.2'))
    assert not mac_ok(os.urandom(KEY_BYTES), mac, payload)
    assert split_signed(b"{" + data[0][1:]) is None  # not hexadecimal: not the signed form
