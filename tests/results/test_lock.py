"""formctl.results.lock: one writer per folder, refused with the holder's PID, let go always."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from formctl.errors import RunError
from formctl.results import lock
from formctl.results.lock import HELD, LOCK, FolderLock

#: The probe's first line where the system has no ``fcntl`` (the fallback lock file).
NO_FCNTL = "import sys\nsys.modules['fcntl'] = None\n"


@pytest.fixture(params=["system", "exclusive-file"])
def kind(request, monkeypatch):
    """Each test with the system's lock and with the fallback of a system without one."""
    if request.param == "exclusive-file":
        monkeypatch.setattr(lock, "_try_lock", lock._exclusive_lock)
        monkeypatch.setattr(lock, "_unlock", lock._exclusive_unlock)
    return request.param


def test_a_held_folder_refuses_a_second_writer_naming_the_holder(tmp_path, kind):
    with FolderLock(tmp_path):
        assert (tmp_path / LOCK).read_text() == f"{os.getpid()}\n"
        with pytest.raises(RunError) as err, FolderLock(tmp_path):
            pass
    assert err.value.exit_code == 3
    assert err.value.problems == [
        f"{tmp_path}: in use by another formctl (PID {os.getpid()}); wait for it to end or stop it"
    ]
    assert not (tmp_path / LOCK).exists()
    with FolderLock(tmp_path):  # free again
        pass


def test_an_interrupt_lets_the_lock_go(tmp_path, kind):
    with pytest.raises(KeyboardInterrupt), FolderLock(tmp_path):
        raise KeyboardInterrupt
    assert not (tmp_path / LOCK).exists() and not (tmp_path / HELD).exists()
    with FolderLock(tmp_path):
        pass


#: A process that holds the lock until it is killed.
HOLDER = (
    "import sys, time\n"
    "from formctl.results.lock import FolderLock\n"
    "with FolderLock(sys.argv[1]):\n"
    "    print('holding', flush=True)\n"
    "    time.sleep(60)\n"
)


@pytest.mark.parametrize("prelude", ["", NO_FCNTL], ids=["system", "exclusive-file"])
def test_another_process_is_refused_and_a_dead_holders_file_is_no_lock(tmp_path, prelude):
    probe = prelude + (
        "import sys\n"
        "from formctl.errors import RunError\n"
        "from formctl.results.lock import FolderLock\n"
        "try:\n"
        "    with FolderLock(sys.argv[1]):\n"
        "        print('took it')\n"
        "except RunError as exc:\n"
        "    print(exc.problems[0])\n"
    )

    def other() -> str:
        run = subprocess.run(
            [sys.executable, "-c", probe, str(tmp_path)], capture_output=True, text=True, check=True
        )
        return run.stdout.strip()

    holder = subprocess.Popen(
        [sys.executable, "-c", prelude + HOLDER, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "holding\n"
        assert other() == (
            f"{tmp_path}: in use by another formctl (PID {holder.pid}); "
            "wait for it to end or stop it"
        )
    finally:
        holder.kill()  # SIGKILL: no clean-up, its files stay behind
        holder.wait()
    assert (tmp_path / LOCK).read_text() == f"{holder.pid}\n"
    assert other() == "took it"
    assert not (tmp_path / LOCK).exists() and not (tmp_path / HELD).exists()


def test_an_unwritable_folder_is_a_run_error_naming_it(tmp_path):
    with pytest.raises(RunError, match="cannot lock the folder"), FolderLock(tmp_path / "gone"):
        pass
