"""Fixtures shared across the test packages.

`wait_for` polls a condition (bounded): tests of threads, links and subprocesses assert on the
state they wait for, never on how long something took. `stopped` waits for every emulated robot
(or the listed ones) to stand at zero speed: the zero frames were sent before the call under test
returned, but the emulator may still be busy with earlier bytes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest

Poll = Callable[..., bool]


def poll(cond: Callable[[], object], timeout: float = 5.0) -> bool:
    """Poll ``cond`` every 10 ms until true or ``timeout`` [s] has passed; its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return bool(cond())


@pytest.fixture(scope="session")
def wait_for() -> Poll:
    """`poll`: ``wait_for(cond, timeout=5.0) -> bool``."""
    return poll


@pytest.fixture(scope="session")
def stopped() -> Poll:
    """``stopped(emu, *robots, timeout=5.0) -> bool``: every robot (or the listed ones) of the
    emulator ends at zero speed."""

    def check(emu: Any, *robots: int, timeout: float = 5.0) -> bool:
        which = robots or range(emu.n)
        return poll(lambda: all(emu.robots[i].speeds == (0, 0) for i in which), timeout)

    return check


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels() -> None:
    """Compile (or load) the simulation kernels once before any test, as a first `formctl run`
    does: a test that checks a command's stderr must not meet the one-time "compiling the
    simulation kernels" notice because it happened to be the first to need one kernel
    (tests/cli/test_first.py checks that notice itself, with the cache state patched)."""
    from formctl.loop.runner import warm_up

    warm_up()
