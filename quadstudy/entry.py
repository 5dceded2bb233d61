"""The ``quadstudy`` command's entry point (``python -m quadstudy`` too): the CLI imported under a
Ctrl-C guard. Loading the CLI takes Python about half a second (typer, numpy, pydantic); a Ctrl-C in
that time ends the command as one at any later moment does (``cli.command``, typer's parsing): the
line "interrupted" and exit 130, not a traceback of whichever import it interrupted."""

import sys

#: The exit code of a command ended by Ctrl-C (SIGINT), as ``cli.EXIT_SIGINT``.
EXIT_INTERRUPTED = 130


def main() -> None:
    try:
        from quadstudy.cli import main as cli_main
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        raise SystemExit(EXIT_INTERRUPTED) from None
    cli_main()
