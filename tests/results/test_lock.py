"""formctl.results.lock: one writer per folder, refused with the holder's PID, let go always."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from formctl.errors import RunError
from formctl.results.lock import LOCK, FolderLock


def test_a_held_folder_refuses_a_second_writer_naming_the_holder(tmp_path):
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


def test_an_interrupt_lets_the_lock_go(tmp_path):
    with pytest.raises(KeyboardInterrupt), FolderLock(tmp_path):
        raise KeyboardInterrupt
    assert not (tmp_path / LOCK).exists()
    with FolderLock(tmp_path):
        pass


def test_another_process_is_refused_and_a_dead_holders_file_is_no_lock(tmp_path):
    probe = (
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

    with FolderLock(tmp_path):
        assert f"(PID {os.getpid()})" in other()
    (tmp_path / LOCK).write_text("999999999\n")  # what a SIGKILLed holder leaves
    assert other() == "took it"
    assert not (tmp_path / LOCK).exists()


def test_an_unwritable_folder_is_a_run_error_naming_it(tmp_path):
    with pytest.raises(RunError, match="cannot lock the folder"), FolderLock(tmp_path / "gone"):
        pass
