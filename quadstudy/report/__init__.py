"""``quadstudy report``: the paper's tables regenerated from what ``quadstudy run`` wrote, and every
study's own table, no simulation.

    reports = build_report(Path("results"))     # one ProfileReport per profile found
    print(render(reports, "markdown"))          # or "csv", "latex", "json"
    build_report(root, TableRequest(pivot="horizon,mass", metric="rmse_norm"))   # a pivot per study

Modules: ``collect`` (summaries under a results root, grouped by profile), ``published`` (the
paper's printed numbers, never computed), ``tables`` (Tables 1-4, disturbance, stability as cells),
``study_tables`` (any study's table, pivot and comparison as DataFrames), ``frames`` (those as
display grids and records), ``render`` (the text formats), ``html`` (the page), ``golden`` (the
checked-in golden tables and their comparison).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from quadstudy.report import frames
from quadstudy.report.collect import PROFILE_STUDIES, ProfileResults, ReportError, collect
from quadstudy.report.frames import FrameTable
from quadstudy.report.render import FORMATS as TEXT_FORMATS
from quadstudy.report.render import render
from quadstudy.report.study_tables import check_metric_known, parse_pivot, study_table
from quadstudy.report.tables import Cell, Table, build_tables

#: ``quadstudy report --format``: the text formats of ``render`` and the page of ``html``.
FORMATS = (*TEXT_FORMATS, "html")

#: What each SPEC profile is (SPEC section 6), printed under its heading.
PROFILE_DESCRIPTIONS = {
    "paper": "Table 1 exactly as printed: m = 20 kg for every case.",
    "paper_match": "Table 1, except that the MPC cases use m = 2 kg (model and plant); the PID cases keep "
    "m = 20 kg. Under this reading the paper's MPC numbers of Tables 2-3 are approached.",
}


@dataclass
class ProfileReport:
    """The tables of one profile and where its results came from."""

    profile: str
    sources: list[Path]
    case_count: int
    notes: list[str]
    tables: list[Table]  # the paper's (see ``paper_tables``)
    study_tables: list[FrameTable] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # why a study has no table of those asked for

    @property
    def description(self) -> str:
        return PROFILE_DESCRIPTIONS.get(self.profile, "")

    def records(self) -> list[dict]:
        """One record per cell of the paper's tables (``tables.RECORD_FIELDS``), table by table."""
        return [cell.record() for table in self.tables for cell in table.cells]


@dataclass(frozen=True)
class TableRequest:
    """Which study tables a report shows: by default every case; with ``pivot`` ("ROWS,COLUMNS") the
    ``stat`` of ``metric`` per cell, with ``compare`` ("AXIS=A,B") the relative differences, and
    then nothing else (no paper table)."""

    pivot: str | None = None
    metric: str | None = None
    stat: str = "mean"
    compare: str | None = None

    @property
    def only_study_tables(self) -> bool:
        return self.pivot is not None or self.compare is not None


def paper_tables(results: ProfileResults) -> list[Table]:
    """The paper's tables of a profile. A SPEC profile (``PROFILE_STUDIES``) gets them all, saying what
    to run for the missing ones; any other profile only those whose cases it has (Table 1 with them),
    so a study of one's own gets no "Missing" lines."""
    tables = build_tables(results)
    if results.profile in PROFILE_STUDIES:
        return tables
    present = [table for table in tables if not table.missing]
    return present if any(table.key != "1" for table in present) else []


def _study_frames(results: ProfileResults, request: TableRequest) -> tuple[list[FrameTable], list[str]]:
    """The requested tables of every study of the profile (in the order found), and why a study has none."""
    built, skipped = [], []
    for study, cases in results.cases.groupby("study", sort=False):
        try:
            if request.pivot is not None:
                built.append(
                    frames.pivot_frame(
                        cases,
                        str(study),
                        results.profile,
                        *parse_pivot(request.pivot),
                        request.metric,
                        request.stat,
                    )
                )
            if request.compare is not None:
                built.append(frames.compare_frame(cases, str(study), results.profile, request.compare))
            if not request.only_study_tables:
                built.append(frames.case_frame(cases, str(study), results.profile))
        except ReportError as error:
            skipped += error.lines
    return built, skipped


def profile_report(results: ProfileResults, request: TableRequest = TableRequest()) -> ProfileReport:
    built, skipped = _study_frames(results, request)
    tables = [] if request.only_study_tables else paper_tables(results)
    return ProfileReport(
        results.profile, results.sources, len(results.cases), results.notes, tables, built, skipped
    )


def build_report(results_root: Path, request: TableRequest = TableRequest()) -> list[ProfileReport]:
    """Every profile's tables from the summaries under ``results_root`` (a results root or one study
    folder). Raises ``ReportError`` when there is nothing to report, or when ``request`` asks for a
    pivot or comparison that no study can give (one line per study saying why)."""
    collected = collect(Path(results_root))
    if request.pivot is not None and request.metric is not None:
        check_metric_known(
            [results.cases for results in collected], request.metric
        )  # said once, not per study
    reports = [profile_report(results, request) for results in collected]
    if request.only_study_tables and not any(report.study_tables for report in reports):
        raise ReportError(list(dict.fromkeys(line for report in reports for line in report.skipped)))
    return reports


__all__ = [
    "FORMATS",
    "Cell",
    "FrameTable",
    "ProfileReport",
    "ReportError",
    "Table",
    "TableRequest",
    "build_report",
    "profile_report",
    "render",
    "study_table",
]
