"""How a run stops before its end: an interrupt (Ctrl-C, SIGTERM) or a results file it cannot write.

Either way the logs already computed are written, ``summary.csv`` lists the cases written so far,
and the run ends with one line and its exit code: 130 for SIGINT, 143 for SIGTERM (128 + the
signal, as a shell reports them), 2 for a write failure; ``--resume`` then runs only what is missing.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from quadstudy.errors import EXIT_BAD_INPUT, QuadstudyError

EXIT_SIGINT, EXIT_SIGTERM = 128 + signal.SIGINT, 128 + signal.SIGTERM


class Terminated(Exception):
    """SIGTERM arrived (raised in the main thread by ``sigterm_raises``)."""


class RunStopped(QuadstudyError):
    """The run stopped early; ``lines`` says why, how much is written and how to go on."""

    def __init__(self, cause: BaseException, written: int, total: int, folder: Path) -> None:
        progress = f"{written} of {total} cases written"
        if isinstance(cause, QuadstudyError):  # a results file could not be written
            self.exit_code = EXIT_BAD_INPUT
            last = (
                f"{cause.lines[-1]}; {progress} (listed in {folder}/summary.csv); "
                "fix it and rerun with --resume"
            )
            lines = [*cause.lines[:-1], last]
        else:
            self.exit_code = EXIT_SIGTERM if isinstance(cause, Terminated) else EXIT_SIGINT
            lines = [f"interrupted: {progress}; rerun with --resume"]
        super().__init__(lines)


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """Inside the block SIGTERM raises ``Terminated`` in the main thread (so the run stops as it
    does on Ctrl-C); the previous handler is restored after it."""

    def handler(signum, frame):
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
