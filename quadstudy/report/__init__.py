"""``quadstudy report``: the paper's tables regenerated from what ``quadstudy run`` wrote, no simulation.

    reports = build_report(Path("results"))     # one ProfileReport per profile found
    print(render(reports, "markdown"))          # or "csv", "latex", "json"

Modules: ``collect`` (summaries under a results root, grouped by profile), ``published`` (the
paper's printed numbers, never computed), ``tables`` (Tables 1-4, disturbance, stability as cells),
``render`` (the formats), ``golden`` (the checked-in golden tables and their comparison).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from quadstudy.report.collect import ProfileResults, ReportError, collect
from quadstudy.report.render import FORMATS, render
from quadstudy.report.tables import Cell, Table, build_tables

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
    tables: list[Table]

    @property
    def description(self) -> str:
        return PROFILE_DESCRIPTIONS.get(self.profile, "")

    def records(self) -> list[dict]:
        """One record per cell (``tables.RECORD_FIELDS``), table by table."""
        return [cell.record() for table in self.tables for cell in table.cells]


def profile_report(results: ProfileResults) -> ProfileReport:
    return ProfileReport(results.profile, results.sources, len(results.cases), results.notes, build_tables(results))


def build_report(results_root: Path) -> list[ProfileReport]:
    """Every profile's tables from the summaries under ``results_root``. Raises ``ReportError``."""
    return [profile_report(results) for results in collect(Path(results_root))]


__all__ = ["FORMATS", "Cell", "ProfileReport", "ReportError", "Table", "build_report", "profile_report", "render"]
