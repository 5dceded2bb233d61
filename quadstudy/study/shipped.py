"""The studies that ship inside the package: the paper's (``studies/*.yaml``) and the examples
(``studies/examples/``), with the data files they read. ``quadstudy run paper`` finds one by name,
``quadstudy init DIR`` copies them all, so both work outside the checkout.

In the checkout ``quadstudy/studies`` is a link to the top-level ``studies/`` folder (one copy of
each file); an installed package holds the files themselves (package data).
"""

from __future__ import annotations

import difflib
import shutil
from importlib.resources import files
from pathlib import Path

from quadstudy.errors import QuadstudyError
from quadstudy.study.reading import StudyError

#: The files ``init`` copies (study files and the data they read), relative to the shipped folder.
SHIPPED_PATTERNS = ("*.yaml", "examples/*.yaml", "examples/*.csv")


def shipped_folder() -> Path:
    """The folder of the shipped studies (inside the installed package)."""
    return Path(str(files("quadstudy") / "studies"))


def shipped_files() -> list[Path]:
    """Every shipped file, relative to ``shipped_folder()``, sorted."""
    root = shipped_folder()
    return sorted(path.relative_to(root) for pattern in SHIPPED_PATTERNS for path in root.glob(pattern))


def shipped_studies() -> dict[str, Path]:
    """Study name (the file's stem: ``paper``, ``gusts``) -> its shipped file."""
    root = shipped_folder()
    return {path.stem: root / path for path in shipped_files() if path.suffix == ".yaml"}


def resolve(source: str | Path) -> Path:
    """The study file ``source`` names: an existing file, else a shipped study of that name. A name
    that is neither (and does not look like a path) raises ``StudyError`` listing the shipped ones."""
    path = Path(source)
    if path.is_file() or path.suffix or len(path.parts) > 1:
        return path  # a path: reading it says what is wrong with it
    studies = shipped_studies()
    if str(source) in studies:
        return studies[str(source)]
    guess = difflib.get_close_matches(str(source), list(studies), n=1)
    hint = f"did you mean {guess[0]!r}? " if guess else ""
    raise StudyError(
        [
            f"{source}: no such study file, nor a shipped study of that name; {hint}"
            f"shipped: {', '.join(sorted(studies))}"
        ]
    )


def copy_shipped(directory: Path) -> list[Path]:
    """Copy every shipped file into ``directory`` (created if needed), keeping the ``examples/``
    folder; returns the files written. Refuses, copying nothing, when any of them
    exists already (``QuadstudyError``): a study someone edited is never overwritten."""
    directory = Path(directory)
    targets = [(shipped_folder() / name, directory / name) for name in shipped_files()]
    pairs = zip(shipped_files(), targets, strict=False)
    existing = [str(name) for name, (_, target) in pairs if target.exists()]
    if existing:
        raise QuadstudyError(
            f"{directory}: {', '.join(existing)} exist there already; nothing was copied "
            "(choose another folder, or move them)"
        )
    for source, target in targets:
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, target)
    return [target for _, target in targets]
