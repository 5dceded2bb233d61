"""Where a run's files live: ``OUT/<study>/<case id>.mcap`` per case and ``OUT/<study>/summary.csv``.

The names only, so that the read side (report, plots, analysis) knows them without importing the
run side.
"""

from __future__ import annotations

from pathlib import Path

SUMMARY_FILE = "summary.csv"
LOG_SUFFIX = ".mcap"


def log_path(study_dir: Path, case_id: str) -> Path:
    """The MCAP log of case ``case_id`` in the study folder ``study_dir``."""
    return Path(study_dir) / f"{case_id}{LOG_SUFFIX}"
