"""Figures of a results folder, regenerated from its MCAP logs (``quadstudy plot``).

For each study folder (one ``*.mcap`` per case, as ``quadstudy run`` writes them):

- the paper's figures 2-10 (``paper.PAPER_FIGURES``), each when the cases it needs are there;
- the stability overview (``stability_overview``) and table (``stability.csv``, ``stability.md``) of
  every MPC case that logged V*;
- per case, under ``cases/``: ``<id>_tracking`` (outputs and reference), ``<id>_inputs`` (rotor
  inputs and their bound) and, for an MPC, ``<id>_vstar`` (V*(k)).

``plot_results`` returns one ``PlotReport`` per study folder: the files written and, one line each,
what was skipped and why. Rendering is headless (Agg); matplotlib is only imported by this package.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadstudy.analysis import stability
from quadstudy.analysis.stability import CaseRecord
from quadstudy.plots import figures
from quadstudy.plots.paper import PAPER_FIGURES, Missing
from quadstudy.plots.style import FORMATS, save

CASES_DIR = "cases"
OVERVIEW = "stability_overview"

__all__ = ["FORMATS", "PlotReport", "plot_folder", "plot_results", "study_folders"]


@dataclass
class PlotReport:
    """What ``plot_folder`` did for one study folder."""

    folder: Path
    out_dir: Path
    written: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    stability_rows: list[dict] = field(default_factory=list)


def study_folders(results: Path) -> list[Path]:
    """``results`` itself if it holds case logs, else its sub-folders that do (sorted)."""
    results = Path(results)
    if any(results.glob("*.mcap")):
        return [results]
    return sorted(p for p in results.iterdir() if p.is_dir() and any(p.glob("*.mcap"))) if results.is_dir() else []


def plot_results(results: Path, out: Path | None = None, fmt: str = "png") -> list[PlotReport]:
    """Plot every study folder under ``results`` (see ``study_folders``).

    out: where figures go; default ``<study folder>/figures``. With a single study folder the
    figures go straight into ``out``, with several into ``out/<study folder name>/``.
    Raises ValueError for an unknown ``fmt`` (one of ``FORMATS``) or when no case log is found.
    """
    if fmt not in FORMATS:
        raise ValueError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    folders = study_folders(results)
    if not folders:
        raise ValueError(f"--results: no *.mcap case logs in {results} or its sub-folders")
    reports = []
    for folder in folders:
        if out is None:
            target = folder / "figures"
        else:
            target = Path(out) if len(folders) == 1 else Path(out) / folder.name
        reports.append(plot_folder(folder, target, fmt))
    return reports


def plot_folder(folder: Path, out_dir: Path, fmt: str = "png") -> PlotReport:
    """All figures and the stability table of one study folder, written into ``out_dir``."""
    records, problems = stability.read_results(folder)
    report = PlotReport(Path(folder), Path(out_dir), skipped=problems)
    usable = []
    for record in records:
        if record.trajectory.samples == 0:
            report.skipped.append(f"{record.id}: no samples ({record.trajectory.status}: {record.trajectory.message})")
        else:
            usable.append(record)
    _paper(usable, report, fmt)
    _stability(usable, report, fmt)
    _cases(usable, report, fmt)
    return report


def _write(report: PlotReport, name: str, figure, fmt: str) -> None:
    report.written.append(save(figure, report.out_dir / f"{name}.{fmt}"))


def _paper(records: list[CaseRecord], report: PlotReport, fmt: str) -> None:
    for entry in PAPER_FIGURES:
        try:
            built = entry.build(records)
        except Missing as why:
            report.skipped.append(f"{', '.join(entry.names)}: {why}")
            continue
        for name, figure in zip(entry.names, built):
            _write(report, name, figure, fmt)


def _stability(records: list[CaseRecord], report: PlotReport, fmt: str) -> None:
    rows = stability.stability_table(records)
    report.stability_rows = rows
    if not rows:
        report.skipped.append(f"{OVERVIEW}, stability table: no MPC case with a logged V*")
        return
    report.written += stability.write_table(rows, report.out_dir)
    title = f"{report.folder.name}: value-function stability of every MPC case"
    _write(report, OVERVIEW, figures.stability_overview_figure(rows, title), fmt)


def _cases(records: list[CaseRecord], report: PlotReport, fmt: str) -> None:
    for record in records:
        base = f"{CASES_DIR}/{record.id}"
        _write(report, f"{base}_tracking", figures.tracking_figure(record), fmt)
        _write(report, f"{base}_inputs", figures.inputs_figure([record], title=f"{record.id}: inputs"), fmt)
        if record.is_mpc and np.any(np.isfinite(record.trajectory.cost)):
            _write(report, f"{base}_vstar", figures.case_vstar_figure(record), fmt)
