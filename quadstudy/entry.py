"""The ``quadstudy`` command's entry point (``python -m quadstudy`` too): the CLI imported and typer's
command built under a Ctrl-C guard. Loading the CLI takes Python about half a second (typer, numpy,
pydantic); a Ctrl-C there ends the command as one in a command does (``cli.command``): the line
"interrupted" and exit 130, not a traceback of whichever import it interrupted. (While typer parses
the arguments, typer ends it with exit 130 and no line; in Python's own start-up, the first ~0.05 s,
nothing of quadstudy runs yet. Under ``python -m``, Python 3.11 ends a process that met a
KeyboardInterrupt by SIGINT, which a shell reports as 130 too.)"""

import sys

from quadstudy.run.stop import EXIT_SIGINT  # (signal and pathlib: loaded in milliseconds)


def main() -> None:
    try:
        from quadstudy.cli import main as cli_main

        cli_main()
    except KeyboardInterrupt:  # (one inside a command or typer's parsing is handled there)
        sys.stderr.write("interrupted\n")
        raise SystemExit(EXIT_SIGINT) from None
