"""Fixtures shared across the test packages.

Pose keys: every test session gets a config folder of its own (``XDG_CONFIG_HOME``), so the
default pose key that `formctl drive`, `track` and `emulate` make and share is the test run's,
never the user's; `session_pose_key` is that key. It is made when the test run starts, so no
command under test meets the one-time "wrote a new pose key" note because it happened to be the
first of its worker to need the key (tests/backends/epuck/test_auth.py makes keys in folders of
its own).

`wait_for` polls a condition (bounded): tests of threads, links and subprocesses assert on the
state they wait for, never on how long something took. `stopped` waits for every emulated robot
(or the listed ones) to stand at zero speed: the zero frames were sent before the call under test
returned, but the emulator may still be busy with earlier bytes.
"""

from __future__ import annotations

import gc
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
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
def _own_config_home(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    saved = {k: os.environ.get(k) for k in ("XDG_CONFIG_HOME", "FORMCTL_POSE_KEY")}
    os.environ["XDG_CONFIG_HOME"] = str(tmp_path_factory.mktemp("config"))
    os.environ.pop("FORMCTL_POSE_KEY", None)
    session_pose_key()
    yield
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def session_pose_key() -> bytes:
    """The default pose key of this test session."""
    from formctl.backends.epuck.auth import resolve_key

    key = resolve_key(None).key
    assert key is not None
    return key


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist the controller compiles (or loads) the kernels before it starts the
    workers, so every worker loads them from numba's cache instead of each compiling them at
    once (two compiles of about 20 s of CPU each on a 2-core machine).

    The test run keeps bytecode (``__pycache__``, ignored by git) even where
    ``PYTHONDONTWRITEBYTECODE`` is set, as `formctl compile` does for formctl's modules: pytest
    then keeps the test modules as it rewrote their asserts, and every worker and every later
    run reads them instead of parsing and rewriting some 200 modules again (4 s of CPU a
    worker, measured with ``pytest --collect-only``). The commands the tests start keep the
    setting they inherit."""
    sys.dont_write_bytecode = False
    if hasattr(config.option, "loadscopereorder"):  # the order of the tests is ours: see below
        config.option.loadscopereorder = False
    workers = getattr(config.option, "numprocesses", None)
    if workers and not hasattr(config, "workerinput") and not config.option.collectonly:
        from formctl.loop.runner import warm_up

        warm_up()


def _shared_fixture(item: pytest.Item) -> str | None:
    """Where the first module- or session-scoped fixture of the test suite that ``item`` uses
    (not an autouse one) lives: its module, or its conftest's folder; None without one."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    for name in info.names_closure:
        for fixture in info.name2fixturedefs.get(name, ()):
            if fixture.scope in ("module", "session") and fixture.baseid.startswith("tests"):
                if name.startswith("_") or name in ("wait_for", "stopped"):
                    continue
                return item.module.__name__ if fixture.scope == "module" else fixture.baseid
    return None


#: The realtime tests in two xdist groups, each on a worker of its own: the robot link's (the
#: backend, its guardian, the ways `formctl drive` exits, drives from the CLI, the plant
#: identified from an emulated drive) and the rest
#: (tracking and the truth stream, datagram threats, the emulated plant, the README's and the
#: tutorial's commands, whose emulated drive is real time: on a worker of lowered priority its
#: emulator missed the link's 0.1 s replies behind the realtime tests' processes). Most
#: realtime tests spend their wall time waiting on the clock, so two at a time leave the cores
#: to the CPU-bound tests.
REALTIME_GROUPS = {
    "realtime-link": (
        "tests/backends/",
        "tests/cli/test_robots.py",
        "tests/cli/test_exit.py",
        "tests/test_live.py",
        "tests/identify/test_identify_emulator.py",
    ),
}
REALTIME_OTHERS = "realtime"


def _realtime_group(item: pytest.Item) -> str:
    path = item.nodeid.split("::", 1)[0]
    for group, paths in REALTIME_GROUPS.items():
        if path.startswith(paths):
            return group
    return REALTIME_OTHERS


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto``: a worker per core for the CPU-bound tests, and one more per realtime group
    (its worker mostly waits on the clock)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (cores or 1) + len(REALTIME_GROUPS) + 1


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """xdist groups (``--dist loadgroup``). Realtime tests run one after the other within
    their group: an emulator answers each request within the link's 0.1 s reply timeout only if
    it is not competing with more drives, emulators and guardians for the same two cores. Tests
    that read one module- or session-scoped fixture (a results tree, a run and its exports)
    run on one worker, which computes it once.

    The order is the order xdist hands the groups out in (its own reordering by size is
    switched off): the realtime groups first, so that each is a fresh worker's first unit (see
    `pytest_runtest_setup`), then the other groups largest first, then single tests, those
    marked ``long`` first, so a long one starts early instead of ending the run alone."""
    groups: dict[int, str] = {}
    for item in items:
        realtime = item.get_closest_marker("realtime") is not None
        group = _realtime_group(item) if realtime else _shared_fixture(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
            groups[id(item)] = group
    size = Counter(groups.values())
    realtime_first = [*REALTIME_GROUPS, REALTIME_OTHERS]

    def order(item: pytest.Item) -> tuple[int, int, bool]:
        group = groups.get(id(item))
        first = realtime_first.index(group) if group in realtime_first else len(realtime_first)
        return first, -size[group] if group else 0, item.get_closest_marker("long") is None

    items.sort(key=order)


#: The niceness a pytest-xdist worker takes at its first test that is not realtime: the kernel
#: then gives a realtime test's emulator, drive and guardian the core whenever they wake (weight
#: 1024 against 110 at nice 10), so their 0.1 s replies do not wait behind the CPU-bound tests.
CPU_BOUND_NICE = 10
_lowered: list[bool] = []  # [True] once this worker lowered its priority


def pytest_runtest_setup(item: pytest.Item) -> None:
    """Under pytest-xdist, a worker lowers its own priority (`CPU_BOUND_NICE`, once: an
    unprivileged process cannot raise it again) at its first test that is not realtime. xdist
    hands each realtime group to a worker as its first unit (the groups are among the largest),
    so no realtime test runs on a lowered worker; if one does, it says so."""
    if not hasattr(item.config, "workerinput") or not hasattr(os, "nice"):
        return
    if item.get_closest_marker("realtime") is None:
        if not _lowered:
            os.nice(CPU_BOUND_NICE)
            _lowered.append(True)
    elif _lowered:
        item.warn(pytest.PytestWarning("a realtime test on a worker of lowered priority"))


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels() -> None:
    """Compile (or load) the simulation kernels once before any test, as a first `formctl run`
    does: a test that checks a command's stderr must not meet the one-time "compiling the
    simulation kernels" notice because it happened to be the first to need one kernel
    (tests/cli/test_first.py checks that notice itself, with the cache state patched).

    Then the heap as it stands (the test modules, formctl, numpy, numba and its kernels) is set
    aside from the cyclic collector (`gc.freeze`, as `formctl.cli.commands` does for a command
    after its imports): a full collection otherwise walks those hundreds of thousands of
    objects again each time, about a tenth of a worker's CPU (perf, whole suite)."""
    from formctl.loop.runner import warm_up

    warm_up()
    gc.collect()
    gc.freeze()


@pytest.fixture(scope="session", autouse=True)
def _apps_converted_once() -> Iterator[None]:
    """`typer.testing.CliRunner.invoke` turns its Typer app into a click command on every call
    (`typer.main.get_command`). For formctl's app, once the command modules are imported, that
    is about 50 ms a call (every registered command converted again, their string annotations
    compiled again) against 3–5 ms for the rest of a ``formctl validate column3``, and most CLI
    tests make several such calls. Here each app is converted once per session and the same
    click command serves every call, as one process of `formctl` serves its one command.

    The conversion is stateless to reuse: click builds a fresh context per call, and
    `formctl.cli.lazy.LazyGroup` converts a command whose module is imported later when it is
    first asked for, as in a fresh process. What this relies on: ``typer.testing`` calling
    ``get_command`` through its module-level name ``_get_command`` (typer 0.29); a typer that
    names it otherwise leaves the calls uncached (the same results, the slower suite)."""
    import functools

    import typer.testing

    converted = getattr(typer.testing, "_get_command", None)
    if converted is None:
        yield
        return
    typer.testing._get_command = functools.cache(converted)  # type: ignore[attr-defined]
    try:
        yield
    finally:
        typer.testing._get_command = converted  # type: ignore[attr-defined]
