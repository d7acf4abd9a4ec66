"""Typed errors raised by the library; the CLI turns each into clear lines and a fixed exit code.

Exit codes (stable, documented in the README):

* 0 — success (a diverged variant is a result, not an error);
* 1 — ``--check`` found a failed criterion or a diverged variant;
* 2 — bad input: a scenario, an override, a grid, a missing file (`InputError`);
* 3 — a run could not be carried out: a robot link failed, the results folder is unwritable
  or another formctl process is writing it (`RunError`, `formctl.results.lock`);
* 130 — interrupted by Ctrl-C, SIGTERM, SIGHUP or SIGQUIT, all alike (not 128 + the signal's
  number: 130 means "interrupted, results up to the interrupt kept"; which signal it was is
  printed and, for `drive`, recorded in summary.json). Ctrl-Z in `drive` suspends, it does not
  end the command.
"""

from __future__ import annotations


class FormctlError(Exception):
    """Base of every error formctl raises on purpose. ``problems`` holds one line per problem."""

    exit_code = 3

    def __init__(self, *problems: str) -> None:
        self.problems = [p for p in problems if p] or ["unknown error"]
        super().__init__("\n".join(self.problems))


class InputError(FormctlError):
    """Something the user gave us is wrong: file, field, override, grid. Exit code 2."""

    exit_code = 2


class ScenarioError(InputError):
    """A scenario file or override failed validation.

    Each problem reads ``file:line: field: message``.
    """


class RunError(FormctlError):
    """A run could not be carried out (link failure, unwritable results). Exit code 3."""

    exit_code = 3
