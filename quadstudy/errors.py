"""The package's one exception root. Every error a user can cause is a ``QuadstudyError``: it carries
``lines`` (one message per problem, each naming the file, key or option it is about) and the exit code
the command line returns for it (``cli`` maps them in one place; no traceback reaches a user)."""

from __future__ import annotations

#: Exit codes of every command: 0 done; 1 a case failed (``run``); 2 bad input or an output that cannot
#: be written; 3 a bug in quadstudy (an error no layer expected). Signals: 130 (SIGINT), 143 (SIGTERM).
EXIT_OK, EXIT_CASE_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3


class QuadstudyError(Exception):
    """A problem the user can fix. ``lines``: one message per problem."""

    exit_code = EXIT_BAD_INPUT

    def __init__(self, lines: str | list[str]) -> None:
        self.lines = [lines] if isinstance(lines, str) else list(lines)
        super().__init__("\n".join(self.lines))
