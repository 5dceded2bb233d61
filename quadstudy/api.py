"""The Python API: what the command line does, for notebooks and scripts, with results as DataFrames.

    import quadstudy
    study = quadstudy.load_study("studies/examples/gusts.yaml")   # a path, a shipped name or a dict
    results = quadstudy.run_study(study)        # in memory; out="results" writes what `quadstudy run` writes
    results.summary                             # one row per case: the columns of summary.csv
    results.trajectory("gusts-q1e3-sine_gust")  # a DataFrame indexed by time (s), ``results.frame``
    results.table(pivot="controller,disturbance", metric="rmse_norm")   # the report's table

``simulate(case)`` runs one case given as a dict (no id or study needed) to the same DataFrame, and
``read_log(path)`` reads a case's MCAP log back into it. A study or case with problems raises
``StudyError`` (``.lines``: the lines ``quadstudy validate`` prints).
"""

from __future__ import annotations

import io
import operator
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

from quadstudy.study.reading import StudyError

if TYPE_CHECKING:
    import pandas as pd

    from quadstudy.run.runner import CaseOutcome
    from quadstudy.study.case import CaseSpec
    from quadstudy.study.definition import Study

__all__ = ["Results", "StudyError", "load_study", "read_log", "run_study", "simulate"]

#: The id and study of a case given to ``simulate`` without them.
DEFAULT_CASE = {"id": "case", "study": "simulate"}


def load_study(source: str | Path | Mapping[str, Any]) -> Study:
    """A study from a YAML file, the name of a shipped study (``"paper"``, ``"gusts"``) or a dict with
    a study file's keys (its relative paths then count from the working directory), validated as
    ``quadstudy validate`` does (within the hard limits of ``study.limits``)."""
    from quadstudy.study.definition import load_study as load
    from quadstudy.study.shipped import resolve

    return load(source if isinstance(source, Mapping) else resolve(source))


def run_study(
    study: Study | str | Path | Mapping[str, Any],
    out: str | Path | None = None,
    jobs: int = 1,
    backend: str | None = None,
    resume: bool = False,
    progress: bool = False,
    *,
    executor: str = "local",
    scheduler: str | None = None,
) -> Results:
    """Run every case of ``study`` (a ``Study``, or what ``load_study`` takes); the ``Results``.

    out: None keeps the logs in memory and writes nothing; a folder gets what ``quadstudy run --out
    OUT`` writes (``OUT/<study>/``: a log per case and summary.csv). jobs: worker processes. backend:
    the QP backend of every MPC case (``run --backend``). resume: reuse the logs in ``out`` of the
    unchanged cases that did not fail. progress: simulated steps so far, on stderr. executor,
    scheduler: as ``run --executor dask --scheduler ADDRESS``. Raises ``StudyError`` for a bad
    study, ``BackendError`` for an unknown or missing backend, ``ValueError`` for resume without out
    or jobs that is not a whole number of at least 1."""
    from quadstudy.backends import backend_class
    from quadstudy.run.runner import RunOptions, with_backend
    from quadstudy.run.runner import run_study as run
    from quadstudy.study.definition import Study

    if not isinstance(study, Study):
        study = load_study(study)
    if backend is not None:
        backend_class(backend)  # an unknown or uninstalled backend, before anything runs
    if resume and out is None:
        raise ValueError("resume=True needs out: the folder whose logs it reuses")
    jobs = _worker_count(jobs)
    options = RunOptions.for_study(
        study, backend=backend, jobs=jobs, executor=executor, scheduler=scheduler, resume=resume
    )
    logs: dict[str, bytes] = {}
    folder = None if out is None else Path(out) / study.name
    outcomes = run(
        study,
        None if out is None else Path(out),
        options=options,
        on_case=_progress(study) if progress else None,
        on_log=logs.__setitem__ if out is None else None,
    )
    cases = {case.id: with_backend(case, backend) for case in study.cases}
    return Results(study, cases, outcomes, folder, logs, options.notes)


def _worker_count(jobs: Any) -> int:
    """``jobs`` as an int of at least 1 (``run --jobs``'s range), else a ValueError saying so."""
    try:
        count = operator.index(jobs) if not isinstance(jobs, bool) else None
    except TypeError:
        count = None
    if count is None or count < 1:
        raise ValueError(f"jobs must be a whole number of worker processes, at least 1; got {jobs!r}")
    return count


def _progress(study: Study) -> Callable[[CaseOutcome], None]:
    """An ``on_case`` that writes the simulated steps done so far on one stderr line."""
    samples = {case.id: case.samples for case in study.cases}
    done = [0]

    def update(outcome: CaseOutcome) -> None:
        done[0] += samples[outcome.case_id]
        end = "\n" if done[0] >= study.steps else ""
        sys.stderr.write(f"\r{study.name}: {done[0]}/{study.steps} steps{end}")
        sys.stderr.flush()

    return update


@dataclass
class Results:
    """A run study: its cases, their outcomes, and their logs (in memory, or in ``folder``).

    summary: the summary DataFrame (as ``pandas.read_csv`` reads summary.csv). cases: case id ->
    resolved case definition (``CaseSpec``; ``.definition()`` gives it as JSON data), in study order.
    trajectory(case_id): the case's DataFrame (``results.frame``). table(...): the report's table.
    notes: what the run had to say (as ``quadstudy run``'s ``note:`` lines).
    """

    study: Study
    cases: dict[str, CaseSpec]
    outcomes: list[CaseOutcome]
    folder: Path | None = None
    logs: dict[str, bytes] = field(default_factory=dict, repr=False)
    notes: list[str] = field(default_factory=list)

    @cached_property
    def summary(self) -> pd.DataFrame:
        import pandas as pd

        from quadstudy.run.runner import summary_text

        return pd.read_csv(io.StringIO(summary_text(outcome.row for outcome in self.outcomes)))

    def trajectory(self, case_id: str) -> pd.DataFrame:
        """The trajectory of case ``case_id`` as a DataFrame indexed by time (s); KeyError for an id
        that is not one of this study's (the message names the closest)."""
        if case_id not in self.cases:
            import difflib

            guess = difflib.get_close_matches(case_id, list(self.cases), n=1)
            raise KeyError(
                f"{case_id!r} is not a case of study {self.study.name!r}"
                + (f"; did you mean {guess[0]!r}?" if guess else "")
            )
        if self.folder is None:
            return _frame_of_log(self.logs[case_id])
        from quadstudy.results.layout import log_path

        return read_log(log_path(self.folder, case_id))

    def table(
        self,
        pivot: str | tuple[str, str] | None = None,
        metric: str | None = None,
        stat: str = "mean",
        compare: str | None = None,
    ) -> pd.DataFrame:
        """The report's table of this study (``report.study_tables.study_table``): one row per case;
        with ``pivot="ROWS,COLUMNS"`` and ``metric``, ``stat`` (mean, std, min, max, count) of the
        metric over the ok cases of each cell (seeds aggregated); with ``compare="AXIS=A,B"``, the
        relative difference of every metric between two values of one axis."""
        from quadstudy.report.study_tables import study_table

        return study_table(self.summary, pivot=pivot, metric=metric, stat=stat, compare=compare)


def simulate(case: Mapping[str, Any]) -> pd.DataFrame:
    """One case from a dict of a study file's case settings (``duration``, ``reference``,
    ``controller``, ...; ``id`` and ``study`` optional), simulated in this process: its trajectory
    DataFrame (``results.frame``; ``.attrs["status"]`` says whether it diverged). Raises
    ``StudyError`` for invalid settings; an error inside the simulation is raised as it is."""
    from quadstudy.results.frame import trajectory_frame
    from quadstudy.run.simulate import simulate as run_case
    from quadstudy.study.case import CaseSpec
    from quadstudy.study.definition import DATA_SOURCE, validate_data

    spec = validate_data(CaseSpec, {**DEFAULT_CASE, **case}, DATA_SOURCE)
    return trajectory_frame(run_case(spec), spec.id)


def read_log(path: str | Path) -> pd.DataFrame:
    """The trajectory DataFrame of a case's MCAP log (``results.frame``), as ``simulate`` gives it."""
    return _frame_of_log(Path(path))


def _frame_of_log(source: Path | bytes) -> pd.DataFrame:
    from quadstudy.results.frame import trajectory_frame
    from quadstudy.results.mcaplog import read_case_log, to_trajectory

    log = read_case_log(source)
    return trajectory_frame(to_trajectory(log), log.case_id)
