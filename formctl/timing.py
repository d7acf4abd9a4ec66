"""Where a command's time goes: `phase`, a ``with`` block that logs how long it took.

The library logs through `logging` only (``logging.getLogger(__name__)``, under the ``formctl``
logger); ``formctl -v`` (`formctl.cli.verbosity`) shows these records on stderr, and without
it nothing is shown or formatted.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterator


@contextlib.contextmanager
def phase(log: logging.Logger, what: str) -> Iterator[None]:
    """Log ``what: 1.234 s`` at INFO on ``log`` when the block ends (also when it raises)."""
    if not log.isEnabledFor(logging.INFO):
        yield
        return
    t0 = time.perf_counter()
    try:
        yield
    finally:
        log.info("%s: %.3f s", what, time.perf_counter() - t0)
