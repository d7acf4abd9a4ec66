"""formctl leaves Python's and numba's machinery as it finds it: no import hook is installed
when formctl imports its kernels and command modules (an import hook is an internal of the
import system and of the libraries it steers, and breaks with their next release)."""

from __future__ import annotations

import subprocess
import sys

PROBE = """
import sys
before = list(sys.meta_path)
import formctl.kernels, formctl.results.cells, formctl.cli.run, formctl.cli.sweep
import formctl.cli.report, formctl.cli.export
added = [type(f).__qualname__ for f in sys.meta_path if f not in before]
print(added)
"""


def test_importing_formctl_installs_no_import_hook():
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
