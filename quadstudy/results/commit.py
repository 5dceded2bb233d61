"""Group commit: a study's case logs are made durable together, in batches, instead of one by one.

Writing one log atomically costs two fsyncs (the file, then its folder after the rename); on a
2,000-case sweep they were two thirds of the run. A ``LogBatch`` writes each log to its exclusive
temporary (``atomic.create_temporary``) without waiting for the disk, and once ``max_files`` logs
are waiting or the oldest has waited ``max_seconds``, it commits them: every temporary is made
durable, then every one is renamed to its final name, then the folder is fsynced once. The commit
runs in a thread, one batch at a time, while the run goes on computing and writing the next batch.

On Linux (5.8 on, local file systems: ``SYNCFS_FILE_SYSTEMS``) the temporaries are made durable by
one ``syncfs`` of their file system (``_SYNCFS``) instead of one fsync each: on ext4 every fsync
commits the journal, and 64 of them per batch cost the 2,000-case sweep ~0.7 s of its ~5 s (the
kernel's work slows the computing thread too). syncfs also writes out other programs' pending data
on that file system, and it reports a write-back error of any file there (Linux 5.8+), which then
fails the batch. Elsewhere, one fsync per file.

The promise (docs/failure-modes.md):
- crash or ``kill -9`` of the run: a log exists under its final name only once its bytes were all
  written (it was renamed from a complete temporary), so every log ``--resume`` finds is whole;
  temporaries are removed by the next run;
- power loss: a log under its final name was made durable before the rename, so it is whole too; the
  renames of the last uncommitted batch (at most ``max_files`` logs, about ``max_seconds`` of work)
  may be lost, and ``--resume`` runs those cases again;
- a case is reported finished (``on_durable``) only once its batch is committed.
"""

from __future__ import annotations

import ctypes
import errno
import functools
import os
import re
import sys
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from quadstudy.results.atomic import OutputError, create_temporary, fsync_directory, output_error

#: Logs committed together; and the longest a finished log waits for its commit (s).
MAX_FILES, MAX_SECONDS = 64, 1.0


def _syncfs_function():
    """libc's ``syncfs(fd)`` (Linux), None where there is none. ctypes releases the GIL meanwhile."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        function = ctypes.CDLL(None, use_errno=True).syncfs
    except (OSError, AttributeError):
        return None
    function.argtypes, function.restype = [ctypes.c_int], ctypes.c_int
    return function


_SYNCFS = _syncfs_function()


@dataclass
class _Pending:
    fd: int
    temporary: Path
    path: Path
    on_durable: Callable[[], None]


def _fsync(item: _Pending) -> None:
    try:
        os.fsync(item.fd)
    except OSError as error:
        raise output_error(error, item.temporary) from None


#: What syncfs fails with where it may not be called (a seccomp filter: a container's, a sandbox's),
#: which says nothing of the data: the files are fsynced instead.
_SYNCFS_REFUSED = (errno.ENOSYS, errno.EPERM, errno.EACCES)


#: Local file systems whose syncfs writes every file's data and metadata (as an fsync of each would),
#: used from Linux 5.8 on, whose syncfs reports write-back errors. Elsewhere (FUSE, network file
#: systems, an older kernel) each log is fsynced.
SYNCFS_FILE_SYSTEMS = frozenset({"ext4", "xfs", "btrfs", "f2fs", "tmpfs"})


@functools.lru_cache(maxsize=64)
def _syncfs_trusted(folder: str) -> bool:
    """Whether syncfs makes the files of ``folder`` durable and reports their write-back errors."""
    version = re.match(r"(\d+)\.(\d+)", os.uname().release) if hasattr(os, "uname") else None
    if version is None or (int(version[1]), int(version[2])) < (5, 8):
        return False
    return _file_system_type(os.path.realpath(folder)) in SYNCFS_FILE_SYSTEMS


def _file_system_type(path: str) -> str | None:
    """The type of the file system holding ``path`` (an absolute real path): that of its deepest
    mount point in /proc/self/mountinfo, None when it cannot be read."""
    try:
        lines = Path("/proc/self/mountinfo").read_text().splitlines()
    except OSError:
        return None
    deepest, kind = "", None
    for line in lines:
        fields = line.split(" ")
        if "-" not in fields[6:] or len(fields) < 5:
            continue
        mount = re.sub(r"\\([0-7]{3})", lambda octal: chr(int(octal[1], 8)), fields[4])
        inside = path == mount or path.startswith(mount.rstrip("/") + "/")
        if inside and len(mount) >= len(deepest):
            deepest, kind = mount, fields[fields.index("-", 6) + 1]
    return kind


def _make_durable(items: list[_Pending], folder: Path) -> None:
    """Every temporary of ``items`` on disk: one syncfs of their file system, or one fsync each."""
    if _SYNCFS is not None and _syncfs_trusted(str(folder)):
        if _SYNCFS(items[0].fd) == 0:
            return
        code = ctypes.get_errno() or errno.EIO
        if code not in _SYNCFS_REFUSED:
            raise output_error(OSError(code, os.strerror(code)), folder)
    for item in items:
        _fsync(item)


def _close_and_rename(item: _Pending) -> None:
    os.close(item.fd)
    item.fd = -1
    try:
        os.replace(item.temporary, item.path)
    except OSError as error:
        item.temporary.unlink(missing_ok=True)
        raise output_error(error, item.path) from None


class LogBatch:
    """Files of one folder written now and made durable together (see the module docstring).

    Use as a context manager: on leaving it, normally or by an exception (an interrupt), the batch
    in flight is waited for and what is waiting committed, so every log handed to ``add`` in full
    is kept. Raises ``OutputError``
    naming the path on any write, fsync or rename failure: a log that could not be written in full
    is removed and the complete ones before it committed; when an fsync or rename fails, the logs
    of that batch not yet renamed are removed, the ones committed before stay."""

    def __init__(
        self,
        folder: Path,
        max_files: int = MAX_FILES,
        max_seconds: float = MAX_SECONDS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.folder = Path(folder)
        self.max_files, self.max_seconds, self._clock = max_files, max_seconds, clock
        self._pending: list[_Pending] = []
        self._oldest = 0.0
        # one batch at a time is committed by a thread while the run goes on (fsync releases the GIL)
        self._committer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="log-commit")
        self._in_flight: Future | None = None

    def add(self, path: Path, data: bytes, on_durable: Callable[[], None]) -> None:
        """Write ``data`` for ``path`` (in this batch's folder); ``on_durable`` is called (in this
        thread, on a later ``add`` or on leaving the batch) once it is committed."""
        fd, temporary = create_temporary(Path(path))
        if not self._pending:
            self._oldest = self._clock()
        self._pending.append(_Pending(fd, temporary, Path(path), on_durable))
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
        except OSError as error:  # this log is lost; the complete ones before it are kept
            failed = self._pending.pop()
            os.close(failed.fd)
            failed.temporary.unlink(missing_ok=True)
            self.commit()
            raise output_error(error, path) from None
        if len(self._pending) >= self.max_files or self._clock() - self._oldest >= self.max_seconds:
            self._collect()
            items, self._pending = self._pending, []
            self._in_flight = self._committer.submit(_commit, items, self.folder)

    def commit(self) -> None:
        """Wait for the batch in flight, then commit what is waiting; report them durable."""
        self._collect()
        items, self._pending = self._pending, []
        _report(*_commit(items, self.folder))

    def _collect(self) -> None:
        """Wait for the batch in flight and report it (its error, if any, raised here)."""
        if self._in_flight is not None:
            future, self._in_flight = self._in_flight, None
            _report(*future.result())

    def __enter__(self) -> LogBatch:
        return self

    def __exit__(self, kind, error, traceback) -> None:
        try:
            self.commit()
        finally:
            self._committer.shutdown(wait=True)


def _commit(items: list[_Pending], folder: Path) -> tuple[list[_Pending], OutputError | None]:
    """Make every file durable, rename each to its final name, fsync the folder once: (the items
    renamed, the error that stopped it or None). What was not renamed is removed."""
    committed: list[_Pending] = []
    try:
        if items:
            _make_durable(items, folder)
        for item in items:
            _close_and_rename(item)
            committed.append(item)
        if committed:
            fsync_directory(folder)
    except OutputError as error:
        _discard(items[len(committed) :])
        return committed, error
    return committed, None


def _report(committed: list[_Pending], error: OutputError | None) -> None:
    for item in committed:
        item.on_durable()
    if error is not None:
        raise error


def _discard(items: list[_Pending]) -> None:
    """Remove the temporaries of ``items`` (their logs are lost, the cases rerun by ``--resume``)."""
    for item in items:
        if item.fd >= 0:
            os.close(item.fd)
        item.temporary.unlink(missing_ok=True)
