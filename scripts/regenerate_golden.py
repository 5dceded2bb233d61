"""Regenerate the golden tables on purpose: rerun both SPEC profiles into a temporary folder and
rewrite ``tests/golden/`` (or GOLDEN_DIR). Review the diff before committing it::

    python scripts/regenerate_golden.py [GOLDEN_DIR]

The comparison itself (tolerances, cell by cell) is ``quadstudy.report.golden``; the report package
only reads results, this script is what runs studies to make them.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from quadstudy.report import build_report
from quadstudy.report.collect import PROFILE_STUDIES
from quadstudy.report.golden import COMMAND, VERSIONS_FILE, current_versions
from quadstudy.report.render import csv_text
from quadstudy.run.runner import run_study
from quadstudy.study.definition import load_study

REPO = Path(__file__).resolve().parents[1]


def run_profiles(repo: Path, out_root: Path) -> None:
    """Run ``studies/paper.yaml`` and ``studies/paper_match.yaml`` of ``repo`` into ``out_root``."""
    for study_file in PROFILE_STUDIES.values():
        run_study(load_study(repo / study_file), out_root)


def write_golden(results_root: Path, golden_dir: Path) -> list[Path]:
    """Write every SPEC profile's records and ``versions.json`` into ``golden_dir``."""
    golden_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for report in build_report(results_root):
        if report.profile in PROFILE_STUDIES:
            path = golden_dir / f"{report.profile}.csv"
            path.write_text(csv_text(report.records()), encoding="utf-8")
            written.append(path)
    versions = {"generated_by": COMMAND, **current_versions()}
    (golden_dir / VERSIONS_FILE).write_text(json.dumps(versions, indent=2) + "\n", encoding="utf-8")
    return [*written, golden_dir / VERSIONS_FILE]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/regenerate_golden.py", description=__doc__)
    parser.add_argument(
        "golden_dir",
        nargs="?",
        default=REPO / "tests" / "golden",
        type=Path,
        metavar="GOLDEN_DIR",
        help="where to write the golden files (default: tests/golden of this checkout)",
    )
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="quadstudy-golden-") as tmp:
        run_profiles(REPO, Path(tmp))
        for path in write_golden(Path(tmp), args.golden_dir):
            print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
