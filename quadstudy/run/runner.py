"""Run a study: simulate every case, write one MCAP log per case and ``summary.csv``.

- Failures are data: a case that raises is recorded as ``failed`` with its error (its log holds no
  samples), one that diverges as ``diverged``; the rest of the study still runs.
- Nothing is lost: the study folder is checked before the first case (``results.folder``); each log
  is written to an exclusive temporary and renamed when complete, made durable with the others of
  its batch (``results.commit``: group commit), so an interrupted run never leaves a truncated file.
  Each log records the content hash of its resolved case and its summary row (metadata record
  ``quadstudy.run``); with ``resume`` a case whose log exists whole (``results.check``), with the same
  hash, status ``ok`` or ``diverged`` and a recorded row equal to the one its data give, is not run
  again (with ``jobs``, the workers check the logs before they compute the rest). A changed case
  has another hash and is rerun; a ``failed`` one is rerun (its failure may have been the
  machine's); a damaged one is rerun and the run says so.
- A run stops early on an interrupt or a write failure (``stop.py``): the computed logs are written,
  ``summary.csv`` lists the cases written so far, ``RunStopped`` says how to go on.
- Where cases run (``executors.py``): this process, ``jobs`` worker processes, or a Dask cluster.
  Workers compute a case and return its log as bytes; only this process writes into the results
  folder. The summary lists the cases in study order whatever the order they finished in.
- Deterministic: a case's numbers depend on its definition only (seeded noise, no clocks), so two
  runs give the same summary, with any executor, except ``summary.TIMING_COLUMNS``.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable, Iterable, Iterator
from contextlib import closing, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quadstudy.analysis.summary import row_from_json, row_record, row_to_json, summarize
from quadstudy.results.atomic import OutputError, write_atomic
from quadstudy.results.check import DamagedLog, check_log
from quadstudy.results.commit import LogBatch
from quadstudy.results.csvtext import csv_text
from quadstudy.results.folder import prepare_study_folder
from quadstudy.results.layout import SUMMARY_FILE, log_path
from quadstudy.results.mcaplog import case_log, encode_case_log, logged_times, to_trajectory
from quadstudy.results.trajectory import Trajectory
from quadstudy.results.versions import package_versions
from quadstudy.run import executors
from quadstudy.run.simulate import simulate
from quadstudy.run.stop import RunStopped, Terminated
from quadstudy.study.case import CaseSpec, definition_hash

if TYPE_CHECKING:  # a worker process needs no study reading (YAML, the study file's models)
    from quadstudy.study.definition import Study

#: The MCAP metadata record that lets ``resume`` reuse a log: case_hash, summary_row (JSON).
RUN_RECORD = "quadstudy.run"
#: Case statuses a resumed run reuses (a failed case is run again).
REUSABLE = ("ok", "diverged", "lost")


@dataclass(frozen=True)
class CaseOutcome:
    case_id: str
    status: str
    message: str
    row: dict
    expected: bool  # False: the case failed, or diverged without ``may_diverge`` (exit code 1)
    reused: bool = False  # taken from an existing log by ``resume``

    @property
    def fallback_steps(self) -> int:
        return int(self.row.get("fallback_steps", 0) or 0)


@dataclass(frozen=True)
class CaseResult:
    """What computing a case gives back to the process that writes the outputs."""

    outcome: CaseOutcome
    log: bytes


@dataclass
class RunOptions:
    """How to run a study. executor: "local" (``jobs`` processes; 1 = this process) or "dask"
    (``scheduler``: the address of a running Dask scheduler)."""

    backend: str | None = None
    jobs: int = 1
    executor: str = "local"
    scheduler: str | None = None
    resume: bool = False
    notes: list[str] = field(default_factory=list)  # what the run wants said (version mismatches, ...)

    @classmethod
    def for_study(cls, study: Study, **settings) -> RunOptions:
        """The options ``settings`` (the fields above) for running ``study``, its advisories noted."""
        return cls(**settings, notes=study.advisories())


def with_backend(case: CaseSpec, backend: str | None) -> CaseSpec:
    """The case with its MPC backend replaced (``run --backend``); PID cases are unchanged."""
    if backend is None or case.controller.kind != "mpc":
        return case
    return case.model_copy(update={"controller": case.controller.model_copy(update={"backend": backend})})


def failed_trajectory(message: str) -> Trajectory:
    """An empty trajectory standing for a case that raised before producing samples."""
    empty = np.zeros((0, 12))
    return Trajectory(
        time=np.zeros(0),
        state=empty,
        reference=np.zeros((0, 4)),
        input=np.zeros((0, 4)),
        disturbance=np.zeros((0, 3)),
        solver_status=[],
        solver_iterations=np.zeros(0, dtype=int),
        solve_time_us=np.zeros(0),
        cost=np.zeros(0),
        qp_solved=np.zeros(0, dtype=bool),
        active_constraints=np.zeros(0, dtype=int),
        stage_cost=np.zeros(0),
        status="failed",
        message=message,
    )


def simulate_case(case: CaseSpec) -> Trajectory:
    """Simulate one case; never raises for the case's own failure (it becomes a ``failed`` one)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            trajectory = simulate(case)
        except Exception as error:
            trajectory = failed_trajectory(f"{type(error).__name__}: {error}")
    if caught:  # numerical warnings belong to the case's record, not to the terminal
        note = f"{len(caught)} warning(s), first: {caught[0].category.__name__}: {caught[0].message}"
        trajectory.message = f"{trajectory.message}; {note}" if trajectory.message else note
    return trajectory


def compute_case(case: CaseSpec) -> CaseResult:
    """Simulate one case and encode its MCAP log (in a worker, or here); the summary row is the one
    the log's record reads back as (``summary.row_record``), so a fresh row and a resumed one are equal."""
    trajectory = simulate_case(case)
    try:
        return _result(case, trajectory)
    except ValueError as error:  # data the log refuses (non-finite): the case failed, say why
        return _result(case, failed_trajectory(f"cannot log the trajectory: {error}"))


def _result(case: CaseSpec, trajectory: Trajectory) -> CaseResult:
    # the row of the sample times the log keeps: the one ``reusable_outcome`` recomputes from the log
    row_text, row = row_record(_summary(case, replace(trajectory, time=logged_times(trajectory.time))))
    definition = case.definition()
    record = {"case_hash": definition_hash(definition), "summary_row": row_text}
    log = encode_case_log(trajectory, definition, package_versions(), extra_metadata={RUN_RECORD: record})
    return CaseResult(_outcome(case, trajectory.status, trajectory.message, row), log)


def _summary(case: CaseSpec, trajectory: Trajectory) -> dict:
    """``summarize``, its numpy warnings kept off the terminal (a huge reference's RMSE overflows to inf,
    which the row shows)."""
    with np.errstate(all="ignore"):
        return summarize(case, trajectory)


def _outcome(case: CaseSpec, status: str, message: str, row: dict, reused: bool = False) -> CaseOutcome:
    expected = status == "ok" or (status in ("diverged", "lost") and case.may_diverge)
    return CaseOutcome(case.id, status, message, row, expected, reused)


def case_log_path(out_dir: Path, case_id: str) -> Path:
    """``out_dir/<case id>.mcap``, refusing any id that would land elsewhere (ids come from
    validated names, so this only guards against a bug)."""
    path = log_path(out_dir, case_id)
    if Path(case_id).name != case_id or case_id.startswith(".") or path.parent != out_dir:
        raise ValueError(f"case id {case_id!r} is not a plain file name")
    return path


def reusable_outcome(case: CaseSpec, out_dir: Path, notes: list[str] | None = None) -> CaseOutcome | None:
    """The recorded outcome of ``case`` if its log exists whole (``results.check``) for the same
    resolved definition (same content hash) with a reusable status, and the summary row it carries
    equals the one recomputed from its data; None when it must run. A log found but not reused for
    damage adds a line to ``notes`` (it is rerun and replaced)."""
    path = case_log_path(out_dir, case.id)
    if not path.is_file():
        return None
    try:
        found = check_log(path)
        records = found.metadata
        record, status = records[RUN_RECORD], records["case"]["status"]
        if record["case_hash"] != case.content_hash() or status not in REUSABLE:
            return None
        row = row_from_json(record["summary_row"])
        if row_to_json(_summary(case, to_trajectory(case_log(found, path)))) != row_to_json(row):
            raise DamagedLog("its summary row differs from the one its data give")
        return _outcome(case, status, records["case"]["message"], row, reused=True)
    except DamagedLog as damage:
        if notes is not None:
            notes.append(f"{path.name}: not reused, {damage}; run again")
        return None
    except Exception:
        return None


def run_study(
    study: Study,
    out_root: Path | None,
    backend: str | None = None,
    on_case: Callable[[CaseOutcome], None] | None = None,
    options: RunOptions | None = None,
    on_log: Callable[[str, bytes], None] | None = None,
) -> list[CaseOutcome]:
    """Run every case of ``study`` into ``out_root/<study>/``; return the outcomes in case order.

    on_case is called once per case as its log is durable (reused ones first), on_log with the id and
    MCAP log of each case computed. ``out_root`` None writes nothing (the logs only reach ``on_log``;
    no ``resume`` then). Raises ``executors.ExecutorError`` when the executor cannot start and
    ``OutputError`` when the study folder cannot take the results (nothing is run then). A failure
    to write mid-run, or an interrupt (``KeyboardInterrupt``, ``Terminated``), stops the run with
    ``RunStopped`` once the logs already computed are written and ``summary.csv`` lists the cases
    written so far."""
    options = options or RunOptions(backend=backend)
    cases = [with_backend(case, options.backend or backend) for case in study.cases]
    if options.resume and out_root is None:
        raise ValueError("resume needs a results folder to reuse logs from")
    client = _dask_client(options) if options.executor == "dask" else None
    try:
        out_dir = (
            None
            if out_root is None
            else prepare_study_folder(
                out_root, study.name, [SUMMARY_FILE, *(log_path(Path(), case.id).name for case in cases)]
            )
        )
        outcomes = _run_cases(cases, out_dir, options, client, on_case, on_log)
    finally:
        if client is not None:
            executors.close_dask(client)
    if out_dir is not None:
        try:  # an interrupt here: every log is written, the summary (atomic) may not be
            write_summary(out_dir / SUMMARY_FILE, (outcome.row for outcome in outcomes))
        except (KeyboardInterrupt, Terminated) as cause:
            raise RunStopped(cause, len(outcomes), len(cases), out_dir) from None
    return outcomes


def _run_cases(
    cases, out_dir: Path | None, options: RunOptions, client, on_case, on_log
) -> list[CaseOutcome]:
    """The outcomes of ``cases``, reused (``--resume``) or computed; ``RunStopped`` when the run stops
    early, after writing the summary of what is written."""
    outcomes: list[CaseOutcome | None] = [None] * len(cases)
    try:
        if options.resume:
            _reuse(cases, outcomes, out_dir, options, client, on_case)
        _compute_missing(cases, outcomes, out_dir, options, client, on_case, on_log)
    except (OutputError, executors.SchedulerLost, KeyboardInterrupt, Terminated) as cause:
        if out_dir is None:
            raise
        _write_partial_summary(out_dir / SUMMARY_FILE, outcomes, cause)
        raise RunStopped(cause, sum(o is not None for o in outcomes), len(cases), out_dir) from None
    finally:
        executors.stop_started_workers()  # the checks' workers, when no computing took them over
    return outcomes


def _reuse(cases, outcomes, out_dir: Path, options: RunOptions, client, on_case) -> None:
    """``resume``: the outcome of each case whose log can be reused (``reusable_outcome``), all of
    them before any case is computed (so an interrupted resume still lists every log it keeps). With
    ``jobs``, the workers check the logs, and are kept to compute the rest; for a Dask cluster, whose
    workers may not see this folder, this process does. The notes on damaged logs, in study order. An
    error reading a log (an I/O error) stops the run here as it would in this process."""
    check = functools.partial(check_case, out_dir)
    if client is None and options.jobs > 1 and len(cases) > 1:
        checked = executors.processes(check, cases, min(options.jobs, len(cases)), keep=True)
    else:
        checked = ((index, check(case)) for index, case in enumerate(cases))
    found: dict[int, list[str]] = {}
    try:
        with closing(checked):
            for index, result in checked:
                if isinstance(result, executors.WorkerDied):  # a log that kills its reader: run the case
                    continue
                if isinstance(result, BaseException):
                    raise result
                outcomes[index], found[index] = result
                if outcomes[index] is not None and on_case:
                    on_case(outcomes[index])
    finally:
        options.notes.extend(note for index in sorted(found) for note in found[index])


def check_case(out_dir: Path, case: CaseSpec) -> tuple[CaseOutcome | None, list[str]]:
    """``resume``'s check of one case's log (in a worker, or here): its recorded outcome when the log
    can be reused (``reusable_outcome``), else None; and the notes on a damaged log found."""
    notes: list[str] = []
    return reusable_outcome(case, out_dir, notes), notes


def _compute_missing(
    cases, outcomes, out_dir: Path | None, options: RunOptions, client, on_case, on_log
) -> None:
    """Compute the cases without an outcome and write their logs in batches (``LogBatch``); an
    outcome is filled in, and ``on_case`` called, once its log is durable (at once without a folder)."""
    todo = [index for index, outcome in enumerate(outcomes) if outcome is None]

    def durable(index: int, outcome: CaseOutcome) -> Callable[[], None]:
        def done() -> None:
            outcomes[index] = outcome
            if on_case:
                on_case(outcome)

        return done

    results = _results([cases[i] for i in todo], options, client)
    # closing: an interrupt in this loop's body ends the workers here, not when the generator is collected
    with LogBatch(out_dir) if out_dir is not None else nullcontext() as batch, closing(results):
        for position, result in results:
            case = cases[todo[position]]
            if isinstance(result, BaseException):  # the executor lost the case: record it as failed
                result = compute_failure(case, f"{type(result).__name__}: {result}")
            if on_log:
                on_log(case.id, result.log)
            done = durable(todo[position], result.outcome)
            if batch is None:
                done()
            else:
                batch.add(case_log_path(out_dir, case.id), result.log, done)


def _write_partial_summary(path: Path, outcomes: list[CaseOutcome | None], cause: BaseException) -> None:
    """The summary of the cases written so far (the run stopped); nothing when writing fails too."""
    try:
        write_summary(path, (outcome.row for outcome in outcomes if outcome is not None))
    except OutputError:
        if not isinstance(cause, OutputError):
            raise


def compute_failure(case: CaseSpec, message: str) -> CaseResult:
    """The result of a case that never came back from its worker."""
    return _result(case, failed_trajectory(message))


def _results(cases: list[CaseSpec], options: RunOptions, client) -> Iterator[tuple[int, object]]:
    if client is not None:
        return executors.dask(compute_case, cases, client)
    if options.jobs > 1 and len(cases) > 1:
        return executors.processes(compute_case, cases, min(options.jobs, len(cases)))
    executors.stop_started_workers()  # a run in this process (one case): they would only share its cores
    return executors.inline(compute_case, cases)


def warm_up() -> None:
    """What a worker process imports before its first case (``executors.start_workers``): the
    simulator (with this module), the MPC and the default QP backend."""
    import quadstudy.controllers.mpc.controller  # noqa: F401
    from quadstudy.backends import DEFAULT_BACKEND, backend_class

    backend_class(DEFAULT_BACKEND)


def _dask_client(options: RunOptions):
    if not options.scheduler:
        raise executors.ExecutorError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
    client = executors.connect_dask(options.scheduler)
    mine = package_versions()
    for worker, versions in executors.worker_versions(client).items():
        differ = sorted(name for name in set(mine) | set(versions) if mine.get(name) != versions.get(name))
        if differ:
            options.notes.append(
                f"worker {worker} has other versions of {', '.join(differ)} than this machine; "
                "each log records the versions that computed it"
            )
    return client


def summary_text(rows: Iterable[dict]) -> str:
    """The summary table as CSV text (one row per case, in the order given; the horizon as integers
    with gaps for PID rows), as pandas writes it (``results.csvtext``)."""
    return csv_text(rows, integer_columns=("horizon",))


def write_summary(path: Path, rows: Iterable[dict]) -> None:
    """Write the summary table atomically (temporary file, then rename)."""
    write_atomic(path, summary_text(rows))


def total_fallback_steps(outcomes: Iterable[CaseOutcome]) -> tuple[int, int]:
    """(steps where the MPC applied a fallback input, cases with any) over ``outcomes``."""
    counts = [outcome.fallback_steps for outcome in outcomes]
    return sum(counts), sum(count > 0 for count in counts)


__all__ = [
    "CaseOutcome",
    "CaseResult",
    "RunOptions",
    "RUN_RECORD",
    "run_study",
    "compute_case",
    "reusable_outcome",
    "check_case",
    "with_backend",
    "failed_trajectory",
    "summary_text",
    "write_summary",
    "total_fallback_steps",
]
