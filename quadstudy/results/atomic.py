"""Atomic file writes: every output goes to a temporary name in its own folder, is flushed to disk,
then renamed over the final name, so a reader (or a run killed half-way) never sees a truncated file.

The temporary name is ``.<name>.tmp-<pid>``: hidden, in the same directory (a rename within one file
system is atomic), and tagged with the writing process so that leftovers of a killed run can be told
from the files of a run still in progress (``remove_stale_temporaries``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_TEMPORARY = re.compile(r"^\..+\.tmp-(\d+)$")


def temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write ``path``'s content to (for writers that want a file name); on a
    normal exit it is fsynced and renamed to ``path``, on an exception removed (``path`` untouched)."""
    path = Path(path)
    temporary = temporary_name(path)
    try:
        yield temporary
        _fsync_file(temporary)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    fsync_directory(path.parent)


def write_atomic(path: str | Path, data: bytes | str) -> None:
    """Write ``data`` (str: UTF-8) to ``path`` atomically."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_directory(directory: Path) -> None:
    """Make a rename durable (POSIX); a no-op where directories cannot be opened."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def remove_stale_temporaries(directory: Path) -> list[Path]:
    """Delete the temporary files in ``directory`` whose writing process no longer exists (a run
    that was killed); those of a live process are left alone. Returns the removed paths."""
    removed = []
    for path in sorted(Path(directory).glob(".*.tmp-*")):
        match = _TEMPORARY.match(path.name)
        if match and not _process_alive(int(match.group(1))):
            path.unlink(missing_ok=True)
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
    return True
