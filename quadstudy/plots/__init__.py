"""Figures of a results folder, regenerated from its MCAP logs (``quadstudy plot``).

For each study folder (one ``*.mcap`` per case, as ``quadstudy run`` writes them), by group
(``GROUPS``, ``only=``):

- ``paper``: the paper's figures 2-10 (``paper.PAPER_FIGURES``), each when the cases it needs are there;
- ``stability``: the stability overview (``stability_overview``) and table (``stability.csv``,
  ``stability.md``) of every MPC case that logged V*;
- ``cases``: per case, under ``cases/``: ``<id>_tracking`` (outputs and reference), ``<id>_inputs``
  (rotor inputs and their bound), ``<id>_xy`` (the path seen from above, for a path that moves in x
  and y) and, for an MPC, ``<id>_vstar`` (V*(k)).

``cases=`` (a glob on case ids) reads only the matching logs, so every figure is drawn from those.
Each log is read once, in this process; the figures are drawn by ``jobs`` worker processes that
inherit the cases read (fork where the platform has it), each styled once. ``plot_results``
returns one ``PlotReport`` per study folder: the files written and, one line each, what was skipped
and why. Rendering is headless (Agg); matplotlib is only imported by this package.
"""

from __future__ import annotations

import fnmatch
import multiprocessing
from collections.abc import Callable, Collection
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadstudy.analysis import stability
from quadstudy.analysis.stability import CaseRecord
from quadstudy.plots import figures, style
from quadstudy.plots.paper import PAPER_FIGURES, Missing
from quadstudy.plots.style import FORMATS, save

CASES_DIR = "cases"
OVERVIEW = "stability_overview"
GROUPS = ("paper", "cases", "stability")

__all__ = ["FORMATS", "GROUPS", "PlotReport", "plot_folder", "plot_results", "study_folders"]


@dataclass
class PlotReport:
    """What ``plot_results`` did for one study folder."""

    folder: Path
    out_dir: Path
    written: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    stability_rows: list[dict] = field(default_factory=list)


@dataclass(frozen=True)
class _Folder:
    """One study folder's cases, read once, and where its figures go."""

    name: str
    records: list[CaseRecord]
    out_dir: Path
    fmt: str
    stability_rows: list[dict]


@dataclass(frozen=True)
class _Task:
    """The figures one worker call draws: a ``PAPER_FIGURES`` entry, one case's, or the overview."""

    folder: int
    kind: str  # "paper" (key: entry index), "case" (key: case index) or "stability"
    key: int = 0


def study_folders(results: Path) -> list[Path]:
    """``results`` itself if it holds case logs, else its sub-folders that do (sorted)."""
    results = Path(results)
    if any(results.glob("*.mcap")):
        return [results]
    return (
        sorted(p for p in results.iterdir() if p.is_dir() and any(p.glob("*.mcap")))
        if results.is_dir()
        else []
    )


def plot_results(
    results: Path,
    out: Path | None = None,
    fmt: str = "png",
    *,
    only: Collection[str] | None = None,
    cases: str | None = None,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[PlotReport]:
    """Plot every study folder under ``results`` (see ``study_folders``).

    out: where figures go; default ``<study folder>/figures``. With a single study folder the
    figures go straight into ``out``, with several into ``out/<study folder name>/``.
    only: the ``GROUPS`` to draw (None: all). cases: a glob on case ids (``stability-*-N10``); only those logs
    are read. jobs: worker processes drawing the figures. progress(done, total) is called with the
    figure tasks finished after each one (and once with 0 before the first).
    Raises ValueError for an unknown ``fmt`` (one of ``FORMATS``) or group, or when no case log is found.
    """
    if fmt not in FORMATS:
        raise ValueError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    only = GROUPS if only is None else tuple(only)
    unknown = sorted(set(only) - set(GROUPS))
    if unknown or not only:
        raise ValueError(f"--only: {', '.join(unknown) or 'nothing'} is not one of {', '.join(GROUPS)}")
    folders = study_folders(results)
    if not folders:
        raise ValueError(f"--results: no *.mcap case logs in {results} or its sub-folders")
    reports, states = [], []
    for folder in folders:
        target = (
            folder / "figures" if out is None else Path(out) if len(folders) == 1 else Path(out) / folder.name
        )
        report, state = _read_folder(folder, target, fmt, cases, "stability" in only)
        reports.append(report)
        states.append(state)
    if cases is not None and not any(state.records for state in states):
        raise ValueError(f"--cases: no case log with samples matches {cases!r} in {results}")
    tasks = _tasks(states, only)
    for task, (written, skipped) in zip(tasks, _execute(tasks, states, jobs, progress), strict=False):
        reports[task.folder].written += written
        reports[task.folder].skipped += skipped
    return reports


def plot_folder(folder: Path, out_dir: Path, fmt: str = "png") -> PlotReport:
    """All figures and the stability table of one study folder, written into ``out_dir``."""
    (report,) = plot_results(folder, out_dir, fmt)
    return report


def _read_folder(
    folder: Path, out_dir: Path, fmt: str, cases: str | None, with_stability: bool
) -> tuple[PlotReport, _Folder]:
    """Read the folder's logs once (those matching ``cases``); write the stability table."""
    select = None if cases is None else (lambda case_id: fnmatch.fnmatchcase(case_id, cases))
    records, problems = stability.read_results(folder, select=select)
    report = PlotReport(Path(folder), Path(out_dir), skipped=problems)
    usable = []
    for record in records:
        if record.trajectory.samples == 0:
            report.skipped.append(
                f"{record.id}: no samples ({record.trajectory.status}: {record.trajectory.message})"
            )
        else:
            usable.append(record)
    rows = stability.stability_table(usable) if with_stability else []
    if with_stability and rows:
        report.stability_rows = rows
        report.written += stability.write_table(rows, report.out_dir)
    elif with_stability:
        report.skipped.append(f"{OVERVIEW}, stability table: no MPC case with a logged V*")
    return report, _Folder(Path(folder).name, usable, Path(out_dir), fmt, rows)


def _tasks(states: list[_Folder], only: Collection[str]) -> list[_Task]:
    tasks = []
    for i, state in enumerate(states):
        if "paper" in only:
            tasks += [_Task(i, "paper", k) for k in range(len(PAPER_FIGURES))]
        if "stability" in only and state.stability_rows:
            tasks.append(_Task(i, "stability"))
        if "cases" in only:
            tasks += [_Task(i, "case", k) for k in range(len(state.records))]
    return tasks


def _execute(
    tasks: list[_Task], states: list[_Folder], jobs: int, progress
) -> list[tuple[list[Path], list[str]]]:
    """Each task's (files written, skipped lines), in task order, drawn here or by ``jobs`` processes."""
    report = progress or (lambda done, total: None)
    report(0, len(tasks))
    if jobs <= 1 or len(tasks) <= 1:
        _start_worker(states)
        try:
            return [_finished(_draw(task), i + 1, len(tasks), report) for i, task in enumerate(tasks)]
        finally:
            _stop_worker()
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else None)
    with ProcessPoolExecutor(
        min(jobs, len(tasks)), mp_context=context, initializer=_start_worker, initargs=(states,)
    ) as pool:
        futures = [pool.submit(_draw, task) for task in tasks]
        done = []
        for i, future in enumerate(futures):
            done.append(_finished(future.result(), i + 1, len(tasks), report))
        return done


def _finished(result, done: int, total: int, report):
    report(done, total)
    return result


_STATES: list[_Folder] = []  # the cases a worker draws from (set by _start_worker)


def _start_worker(states: list[_Folder]) -> None:
    _STATES[:] = states
    style.apply()


def _stop_worker() -> None:
    _STATES.clear()
    style.restore()


def _draw(task: _Task) -> tuple[list[Path], list[str]]:
    state = _STATES[task.folder]
    if task.kind == "paper":
        return _paper(PAPER_FIGURES[task.key], state)
    if task.kind == "stability":
        title = f"{state.name}: value-function stability of every MPC case"
        return [_save(state, OVERVIEW, figures.stability_overview_figure(state.stability_rows, title))], []
    return _case(state.records[task.key], state), []


def _save(state: _Folder, name: str, figure) -> Path:
    return save(figure, state.out_dir / f"{name}.{state.fmt}")


def _paper(entry, state: _Folder) -> tuple[list[Path], list[str]]:
    try:
        built = entry.build(state.records)
    except Missing as why:
        return [], [f"{', '.join(entry.names)}: {why}"]
    return [_save(state, name, figure) for name, figure in zip(entry.names, built, strict=False)], []


def _case(record: CaseRecord, state: _Folder) -> list[Path]:
    base = f"{CASES_DIR}/{record.id}"
    written = [
        _save(state, f"{base}_tracking", figures.tracking_figure(record)),
        _save(state, f"{base}_inputs", figures.inputs_figure([record], title=f"{record.id}: inputs")),
    ]
    if figures.moves_in_plane(record):
        written.append(_save(state, f"{base}_xy", figures.xy_figure(record)))
    if record.is_mpc and np.any(np.isfinite(record.trajectory.cost)):
        written.append(_save(state, f"{base}_vstar", figures.case_vstar_figure(record)))
    return written
