"""Authenticated pose datagrams: the pose key, signing (`Signer`) and checking (`split_signed`,
`mac_ok`).

Any process on the host can send UDP to the pose port of `formctl drive`; a signature tells the
tracker's datagrams from everyone else's. A signed datagram is the hexadecimal HMAC-SHA256 of
the payload under the pose key, one space, then the payload — the JSON pose message of
`formctl.backends.epuck.messages` with two more fields, ``"src"`` (a short name of the sender)
and ``"seq"`` (an integer that grows with every datagram of that sender)::

    3f9a…(64 hex digits)… {"t": 1718000000.123, "src": "camera", "seq": 1718000000123456,
                           "robots": [{"id": 1, "x": 0.412, "y": -0.075, "theta": 1.571}]}

The MAC covers the exact payload bytes, ``src`` and ``seq`` included, and is checked before
the payload is parsed. A receiver keeps the last ``seq`` it accepted from each ``src`` and
refuses one not greater (a replay). `Signer` starts ``seq`` at the Unix time in microseconds,
so a restarted sender goes on above what it sent before.

The key: 32 random bytes (`secrets.token_bytes`), written as 64 hexadecimal digits and a newline
to a file only its owner can read (mode 0600). Where `resolve_key` finds it, first match wins:
a ``--pose-key FILE`` option; the environment variable `KEY_ENV` holding the 64 digits
themselves; the default file `default_key_path` (``$XDG_CONFIG_HOME/formctl/pose.key``, else
``~/.config/formctl/pose.key``). A missing file is created (O_EXCL: an existing file is never
overwritten; written under a temporary name, then linked into place, so no reader sees half a
key); ``--pose-key none`` turns authentication off.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import os
import secrets
import stat
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from formctl.errors import InputError

KEY_ENV = "FORMCTL_POSE_KEY"
"""Environment variable that may hold the pose key as 64 hexadecimal digits."""
KEY_BYTES = 32
"""Length of a pose key [bytes]."""
MAC_HEX = 64
"""Length of the hexadecimal HMAC-SHA256 that starts a signed datagram [bytes]."""
NO_KEY = "none"
"""The ``--pose-key`` value that turns authentication off."""
MAX_SRC = 64
"""Longest ``src`` name a signed datagram may carry [characters]."""
_HEX = frozenset(b"0123456789abcdef")


def default_key_path() -> Path:
    """``$XDG_CONFIG_HOME/formctl/pose.key`` (``~/.config/formctl/pose.key`` without it)."""
    base = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return Path(base) / "formctl" / "pose.key"


def _decode(text: str, where: str) -> bytes:
    digits = text.strip()
    if len(digits) != 2 * KEY_BYTES or not set(digits.lower().encode()) <= _HEX:
        raise InputError(f"{where}: expected the pose key as {2 * KEY_BYTES} hexadecimal digits")
    return bytes.fromhex(digits)


def read_key(path: str | Path) -> bytes:
    """The key in ``path``; `InputError` when it is not a regular file of the current user that
    no one else can read, or not 64 hexadecimal digits."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError as exc:
        raise InputError(f"{p}: cannot read the pose key: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{p}: the pose key must be a regular file")
        if st.st_uid != os.getuid():
            raise InputError(f"{p}: the pose key belongs to another user")
        if st.st_mode & 0o077:
            raise InputError(
                f"{p}: the pose key is readable by others (mode {stat.S_IMODE(st.st_mode):04o}); "
                f"chmod 600 {p}"
            )
        data = f.read(4 * KEY_BYTES)
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        text = ""
    return _decode(text, str(p))


def create_key(path: str | Path) -> bytes:
    """A new key written to ``path`` (mode 0600; missing parent folders made with mode 0700).
    `FileExistsError` when ``path`` exists (it is left alone); `InputError` when it cannot be
    written."""
    p = Path(path)
    key = secrets.token_bytes(KEY_BYTES)
    try:
        p.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        tmp = p.with_name(f".{p.name}.{secrets.token_hex(6)}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(key.hex().encode() + b"\n")
                f.flush()
                os.fsync(f.fileno())
            os.link(tmp, p)  # atomic, and refuses an existing target
        finally:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    except FileExistsError:
        raise
    except OSError as exc:
        raise InputError(f"{p}: cannot write the pose key: {exc.strerror or exc}") from None
    return key


@dataclass(frozen=True)
class PoseKey:
    """The key a command uses (None: poses are not authenticated), where it came from (a file
    path, `KEY_ENV`, or ``none``) and whether this command created the file."""

    key: bytes | None
    where: str
    created: bool = False


def resolve_key(option: str | None) -> PoseKey:
    """The pose key of a command: ``option`` (``--pose-key``: a file, or `NO_KEY`), else the
    environment variable `KEY_ENV`, else `default_key_path`. A file that does not exist is
    created (`create_key`); `InputError` for a key that cannot be read or used."""
    if option is not None and option.strip().lower() == NO_KEY:
        return PoseKey(None, NO_KEY)
    if option is None and os.environ.get(KEY_ENV):
        return PoseKey(_decode(os.environ[KEY_ENV], KEY_ENV), KEY_ENV)
    path = Path(option).expanduser() if option is not None else default_key_path()
    if not os.path.lexists(path):
        try:
            return PoseKey(create_key(path), str(path), created=True)
        except FileExistsError:  # another command made it meanwhile: use theirs
            pass
    return PoseKey(read_key(path), str(path))


def key_for(option: str | None, notice: Callable[[str], None]) -> bytes | None:
    """`resolve_key`'s key (None: authentication off), with a notice when the file was made."""
    chosen = resolve_key(option)
    if chosen.created:
        notice(
            f"wrote a new pose key to {chosen.where} (readable by you only); `formctl drive` "
            "and `formctl track` on this machine find it there (--pose-key elsewhere)"
        )
    return chosen.key


# ----------------------------------------------------------------------------------------------
# the datagram


def mac_of(key: bytes, payload: bytes) -> bytes:
    """The 64 hexadecimal digits (ASCII bytes) of HMAC-SHA256(key, payload)."""
    return hmac.new(key, payload, hashlib.sha256).hexdigest().encode()


def split_signed(data: bytes) -> tuple[bytes, bytes] | None:
    """(mac, payload) of a datagram in the signed form, None when it is not in that form.
    Reads only the first 65 bytes: nothing of the payload is parsed."""
    if len(data) <= MAC_HEX or data[MAC_HEX] != 0x20 or not _HEX.issuperset(data[:MAC_HEX]):
        return None
    return data[:MAC_HEX], data[MAC_HEX + 1 :]


def mac_ok(key: bytes, mac: bytes, payload: bytes) -> bool:
    """Whether ``mac`` is the payload's HMAC under ``key`` (compared in constant time)."""
    return hmac.compare_digest(mac_of(key, payload), mac)


class Signer:
    """Signs the pose messages of one sender: ``src`` [≤ `MAX_SRC` characters] and a ``seq``
    that starts at ``seq0`` (default: Unix time in µs) and grows by one per message."""

    def __init__(self, key: bytes, src: str, seq0: int | None = None) -> None:
        if len(key) != KEY_BYTES:
            raise InputError(f"a pose key has {KEY_BYTES} bytes, got {len(key)}")
        if not 0 < len(src) <= MAX_SRC:
            raise InputError(f"src {src!r}: expected a name of 1 to {MAX_SRC} characters")
        self.key = key
        self.src = src
        self.seq = time.time_ns() // 1000 if seq0 is None else seq0

    def sign(self, message: dict[str, Any]) -> bytes:
        """The datagram of ``message`` (a pose message; its src and seq are the signer's)."""
        self.seq += 1
        payload = json.dumps({**message, "src": self.src, "seq": self.seq}).encode()
        return mac_of(self.key, payload) + b" " + payload

    def sign_json(self, data: bytes) -> bytes:
        """The datagram of the JSON pose message ``data`` (an object, as a tracker makes it)."""
        return self.sign(json.loads(data))
