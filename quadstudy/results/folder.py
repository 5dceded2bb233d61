"""The study folder ``OUT/<study>/`` checked before the first case runs, so that a run which cannot
write its results says so at once, in one line, instead of after an hour of simulation.

- ``OUT`` must be a folder or not exist yet; a link there is resolved explicitly (the user's own
  ``--out``, e.g. ``results -> /big/disk``). ``OUT/<study>`` must be a real folder or not exist: a
  link there (which could redirect the writes of a shared results folder) is refused.
- The folder must take a new file: an exclusive probe file is created and removed (permissions, a
  read-only file system, a full disk, a path beyond the system's limit all show here).
- Every file the run will write (``summary.csv``, each case log) must be absent or a regular file: a
  folder, link or device at such a name is refused.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable
from pathlib import Path

from quadstudy.results.atomic import (
    OutputError,
    create_temporary,
    output_error,
    remove_stale_temporaries,
    shown,
)


def prepare_study_folder(out_root: Path, study: str, file_names: Iterable[str]) -> Path:
    """Create (if needed) and check ``out_root/<study>``; return it (``out_root`` resolved).

    file_names: the names the run will write in it. Raises ``OutputError`` with one line naming
    the path and the problem. Removes the temporaries of killed runs."""
    root = _resolved_root(Path(out_root))
    folder = root / study
    if folder.is_symlink():
        raise OutputError(
            f"{shown(folder)}: is a symbolic link; quadstudy does not write through links "
            f"in a results folder (give --out the folder it points to)"
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{shown(folder)}: is a file, not a folder") from None
    except OSError as error:
        raise output_error(error, error.filename or folder) from None
    _probe(folder / "probe")
    for name in file_names:
        _check_file_slot(folder / name)
    remove_stale_temporaries(folder)
    return folder


def check_output_file(path: Path, option: str) -> None:
    """Refuse, before any work, an output file ``path`` (given by ``option``) that cannot be written:
    its folder missing or not a folder, a folder at its name, a folder that takes no new file."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {shown(path)}: is a folder; give a file name")
    folder = path.parent
    if not folder.is_dir():
        what = "does not exist" if not folder.exists() else "is not a folder"
        raise OutputError(f"{option} {shown(path)}: its folder {shown(folder)} {what}")
    _probe(path)


def _resolved_root(root: Path) -> Path:
    try:
        resolved = root.resolve()
        if resolved.exists() and not resolved.is_dir():
            raise OutputError(f"--out {shown(root)}: is a file, not a folder")
    except OSError as error:
        raise output_error(error, root) from None
    return resolved


def _probe(path: Path) -> None:
    """Create and remove an exclusive temporary beside ``path``: its folder takes new files."""
    fd, probe = create_temporary(path)
    os.close(fd)
    probe.unlink()


def _check_file_slot(path: Path) -> None:
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as error:
        raise output_error(error, path) from None
    if not stat.S_ISREG(mode):
        kind = "folder" if stat.S_ISDIR(mode) else "symbolic link" if stat.S_ISLNK(mode) else "special file"
        raise OutputError(
            f"{shown(path)}: is a {kind}, where the run writes a file; move it away or choose another --out"
        )
