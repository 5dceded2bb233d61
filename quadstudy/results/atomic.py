"""Atomic file writes: every output goes to a temporary file in its own folder, is flushed to disk,
then renamed over the final name, so a reader (or a run killed half-way) never sees a truncated file.

The temporary is ``.<name>.tmp-<pid>-<random>``: hidden, in the same folder (a rename within one file
system is atomic), tagged with the writing process so that leftovers of a killed run can be told from
the files of a run still in progress (``remove_stale_temporaries``), and created exclusively
(``O_CREAT | O_EXCL | O_NOFOLLOW``): a file or link planted at that name makes the write fail, never
redirects it. The final name is replaced by ``os.replace``, which replaces a link, never its target.

Every failure is an ``OutputError`` naming the path and what happened (no space left, read-only, a
folder where a file should be), with the temporary removed and the final name untouched.
"""

from __future__ import annotations

import errno
import os
import re
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from quadstudy.errors import QuadstudyError

_TEMPORARY = re.compile(r"^\..+\.tmp-(\d+)(-[0-9a-f]+)?$")
_EXCLUSIVE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
#: Longest path shown in a message (a path beyond PATH_MAX is shortened in the middle).
_SHOWN = 160


class OutputError(QuadstudyError):
    """A results file or folder could not be written (one line: the path and what happened)."""


def shown(path: str | Path) -> str:
    """``path`` for a message, its middle elided when it is very long."""
    text = str(path)
    return text if len(text) <= _SHOWN else f"{text[:60]}...{text[-(_SHOWN - 63) :]}"


def output_error(error: OSError, path: str | Path) -> OutputError:
    """An ``OutputError`` from an ``OSError`` met while writing ``path``."""
    what = {
        errno.EISDIR: "is a folder, not a file",
        errno.ENOTDIR: "a part of the path is a file, not a folder",
        errno.EEXIST: "exists already (a file or link planted at a temporary's name?)",
        errno.ELOOP: "is a symbolic link",
        errno.ENOENT: f"its folder {shown(Path(path).parent)} does not exist",
    }.get(error.errno)
    return OutputError(f"{shown(path)}: {what or error.strerror or error}")


def temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")


def create_temporary(path: Path) -> tuple[int, Path]:
    """(open descriptor, name) of a new temporary file for ``path``, created exclusively."""
    temporary = temporary_name(path)
    try:
        return os.open(temporary, _EXCLUSIVE, 0o644), temporary
    except OSError as error:  # name the temporary only when something sits at its name
        raise output_error(error, temporary if error.errno in (errno.EEXIST, errno.ELOOP) else path) from None


@contextmanager
def atomic_file(path: str | Path) -> Iterator[BinaryIO]:
    """A binary file to write ``path``'s content to; on a normal exit it is fsynced and renamed to
    ``path`` (and the rename made durable), on an exception removed (``path`` untouched)."""
    path = Path(path)
    fd, temporary = create_temporary(path)
    try:
        with os.fdopen(fd, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException as error:
        temporary.unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise output_error(error, path) from None
        raise
    fsync_directory(path.parent)


def write_atomic(path: str | Path, data: bytes | str) -> None:
    """Write ``data`` (str: UTF-8) to ``path`` atomically."""
    with atomic_file(path) as stream:
        stream.write(data.encode("utf-8") if isinstance(data, str) else data)


def fsync_directory(directory: Path) -> None:
    """Make the renames into ``directory`` durable (POSIX); a no-op where folders cannot be opened."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as error:
        raise output_error(error, directory) from None


def remove_stale_temporaries(directory: Path) -> list[Path]:
    """Delete the temporary files in ``directory`` whose writing process no longer exists (a run
    that was killed); those of a live process, and folders that merely carry such a name, are left
    alone. Returns the removed paths."""
    removed = []
    for path in sorted(Path(directory).glob(".*.tmp-*")):
        match = _TEMPORARY.match(path.name)
        if match and not path.is_dir() and not _process_alive(int(match.group(1))):
            try:
                path.unlink()
            except FileNotFoundError:
                continue
            except OSError as error:
                raise output_error(error, path) from None
            removed.append(path)
    return removed


def _process_alive(pid: int) -> bool:
    if pid == os.getpid() or os.name == "nt":  # on Windows os.kill(pid, 0) would terminate it
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except OverflowError:  # not a process id at all
        return False
    return True
