"""Finding results: every ``<study>/summary.csv`` under a results root, grouped by profile.

Each summary row names its ``profile`` (SPEC section 6); rows of one profile may come from several
folders (``results/paper/`` and ``results/step_response/`` both hold profile ``paper`` cases). A case
id found in more than one folder is taken from the most recently written summary, and the report
says so. Case logs (MCAP, beside the summary) are read only when a table needs them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from quadstudy.errors import QuadstudyError
from quadstudy.results.layout import SUMMARY_FILE
from quadstudy.results.mcaplog import CaseLog, read_case_log

#: Profiles of SPEC section 6, reported first, and the study file that produces each.
PROFILE_STUDIES = {"paper": "studies/paper.yaml", "paper_match": "studies/paper_match.yaml"}
DEFAULT_ROOT = Path("results")  # quadstudy run's --out and quadstudy report's --results default
SOURCE = "source"  # added column: the folder holding the row's summary.csv and MCAP logs


#: Columns every summary row has: what the report groups by.
REQUIRED_COLUMNS = ("case_id", "profile")
#: The summary's naming scheme for number columns (metrics, counts, sizes): prefixes and suffixes.
NUMBER_PREFIXES, NUMBER_SUFFIXES = (
    ("rmse_", "n_", "solve_time_"),
    ("_s", "_pct", "_us", "_steps", "_increases", "_violations", "_worst", "_increase"),
)
NUMBER_COLUMNS = ("samples", "horizon", "mass", "model_mass", "seed", "max_abs_u")


def _is_number_column(name: str) -> bool:
    return name in NUMBER_COLUMNS or name.startswith(NUMBER_PREFIXES) or name.endswith(NUMBER_SUFFIXES)


class ReportError(QuadstudyError):
    """Nothing to report on. ``lines``: one message per problem."""


@dataclass
class ProfileResults:
    """The summary rows of one profile (one per case id) and the folders they came from."""

    profile: str
    cases: pd.DataFrame
    sources: list[Path]
    notes: list[str] = field(default_factory=list)
    root: Path = DEFAULT_ROOT  # the results root they were read from
    _logs: dict[str, CaseLog | str] = field(default_factory=dict, repr=False)

    def log(self, case_id: str) -> CaseLog | str:
        """The case's MCAP log, or a string saying why it cannot be read (cached)."""
        if case_id not in self._logs:
            row = self.cases.loc[self.cases["case_id"] == case_id]
            path = Path(row[SOURCE].iloc[0]) / f"{case_id}.mcap"
            try:
                self._logs[case_id] = read_case_log(path)
            except (OSError, ValueError) as error:
                self._logs[case_id] = f"{path}: {error}"
        return self._logs[case_id]


def study_argument(study: str) -> str:
    """How ``quadstudy run`` names a shipped study from the working directory: its file
    ``studies/<study>.yaml`` in a checkout, else its shipped name (``quadstudy/study/shipped.py``)."""
    path = Path("studies") / f"{study}.yaml"
    return str(path) if path.is_file() else study


def how_to_get(profile: str, study: str, root: Path = DEFAULT_ROOT) -> str:
    """The command that produces a study's cases for a profile (for a table that misses them),
    writing into ``root`` (the report's --results)."""
    out = "" if Path(root) == DEFAULT_ROOT else f" --out {root}"
    if profile == "paper":
        return f"run `quadstudy run {study_argument(study)}{out}` (or `{study_argument('paper')}{out}`)"
    if profile in PROFILE_STUDIES:
        return f"run `quadstudy run {study_argument(profile)}{out}`"
    return f"run a study that includes `{study}` with profile `{profile}`"


def collect(root: Path) -> list[ProfileResults]:
    """Read ``root/summary.csv`` (one study folder) or else every ``root/*/summary.csv`` (a results
    root); one ``ProfileResults`` per profile (SPEC ones first).

    Raises ``ReportError`` when ``root`` holds no summary at all.
    """
    root = Path(root)
    paths = (
        [root / SUMMARY_FILE] if (root / SUMMARY_FILE).is_file() else sorted(root.glob(f"*/{SUMMARY_FILE}"))
    )
    if not paths:
        where = "does not exist" if not root.is_dir() else f"holds no {SUMMARY_FILE} nor */{SUMMARY_FILE}"
        raise ReportError(
            [f"{root}: {where}; run `quadstudy run {study_argument('paper')}` first (or give --results DIR)"]
        )
    frames = [_read_summary(path) for path in paths]
    rows = pd.concat(frames, ignore_index=True)
    present = set(rows["profile"])
    order = [p for p in PROFILE_STUDIES if p in present] + sorted(present - set(PROFILE_STUDIES))
    return [_profile(profile, rows[rows["profile"] == profile], root) for profile in order]


def _read_summary(path: Path) -> pd.DataFrame:
    """One ``summary.csv``, checked to be one: readable CSV text with the identifying columns and
    numbers in the number columns (``ReportError`` naming the file and column otherwise)."""
    if not path.is_file():
        raise ReportError(f"{path}: is not a file (a folder where {SUMMARY_FILE} should be?)")
    try:
        frame = pd.read_csv(path)
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError, ValueError) as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ReportError(f"{path}: not a summary table ({first}); run its study again") from None
    missing = [column for column in REQUIRED_COLUMNS if column not in frame]
    if missing:
        raise ReportError(f"{path}: no {', '.join(missing)} column; not a {SUMMARY_FILE} of quadstudy run")
    for column in (
        c for c in frame.columns if _is_number_column(c) and not pd.api.types.is_numeric_dtype(frame[c])
    ):
        text = frame[column][pd.to_numeric(frame[column], errors="coerce").isna() & frame[column].notna()]
        if len(text):
            raise ReportError(
                f"{path}: column {column}, row {text.index[0] + 2}: {str(text.iloc[0])[:40]!r} "
                "is not a number"
            )
    frame[SOURCE] = str(path.parent)
    frame["_mtime"] = path.stat().st_mtime_ns
    return frame


def _profile(profile: str, rows: pd.DataFrame, root: Path) -> ProfileResults:
    """One row per case id: the newest summary wins; a note names every case found twice."""
    rows = rows.sort_values("_mtime", kind="stable")
    notes = [
        f"{case_id}: found in {len(group)} folders ({', '.join(group[SOURCE])}); using "
        f"{group[SOURCE].iloc[-1]}"
        for case_id, group in rows.groupby("case_id", sort=True)
        if len(group) > 1
    ]
    latest = rows.drop_duplicates("case_id", keep="last").sort_index().drop(columns="_mtime")
    sources = [Path(source) for source in dict.fromkeys(latest[SOURCE])]
    return ProfileResults(profile, latest.reset_index(drop=True), sources, notes, root)
