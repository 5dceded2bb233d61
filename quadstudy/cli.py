"""The ``quadstudy`` command line: a thin layer over the library (imports happen inside commands,
so ``quadstudy --help`` stays fast and imports no solver)."""

from __future__ import annotations

import contextlib
import functools
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup

from quadstudy import __version__
from quadstudy.backends import REGISTRY
from quadstudy.errors import EXIT_BAD_INPUT, EXIT_CASE_FAILED, EXIT_INTERNAL, QuadstudyError
from quadstudy.results.atomic import shown
from quadstudy.run.stop import EXIT_SIGINT, EXIT_SIGTERM, Terminated
from quadstudy.study.limits import (
    DEFAULT_MAX_CASES,
    DEFAULT_MAX_FILE_BYTES,
    DEFAULT_MAX_STEPS,
    HARD_LIMITS,
    INPUT_LIMITS,
    InputLimits,
    Limits,
    machine_max_horizon,
)

STUDY_HELP = "Study file (YAML), or a shipped study's name: paper, gusts, ... (quadstudy init copies them)."
#: Flags show no metavar (typer's default would print <bool> for an option that takes no value).
FLAG = ""


class _UntypedArgument(TyperArgument):
    """An argument whose help shows its name (the metavar) and no type (typer's would print <str>)."""

    def display_type_rich(self, ctx) -> None:
        return None


class _FlagHelp:
    """Shows ``--help`` as a flag, with no metavar (typer's would print <bool>)."""

    def get_help_option(self, ctx):
        option = super().get_help_option(ctx)
        if option is not None:
            option.metavar = FLAG
        return option


class _PlainHelpCommand(_FlagHelp, TyperCommand):
    """A command whose help shows choices, metavars or nothing, never a bare type: ``--help`` as a flag,
    arguments by name."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            if type(param) is TyperArgument:
                param.__class__ = _UntypedArgument


class _PlainHelpGroup(_FlagHelp, TyperGroup):
    """The top-level command, its ``--help`` a flag."""


app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    cls=_PlainHelpGroup,
    help="Batch studies of MPC for quadcopters: run YAML studies, log to MCAP, regenerate the paper's "
    "tables.",
)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"quadstudy {__version__}")
        raise typer.Exit()


#: Whether ``--debug`` asked for tracebacks (set by ``_options``).
_DEBUG = {"on": False}


@app.callback()
def _options(
    version: bool = typer.Option(
        False,
        "--version",
        metavar=FLAG,
        callback=_print_version,
        is_eager=True,
        help="Print the version and exit.",
    ),
    debug: bool = typer.Option(
        False,
        "--debug",
        metavar=FLAG,
        help="Show the traceback of an error instead of its one line (for a bug report).",
    ),
) -> None:
    """Batch studies of MPC for quadcopters: run YAML studies, log to MCAP, regenerate the paper's tables."""
    _DEBUG["on"] = debug


def _fail(lines: list[str], exit_code: int = EXIT_BAD_INPUT) -> None:
    for line in lines:
        typer.echo(line, err=True)
    raise typer.Exit(exit_code)


def command(function: Callable) -> Callable:
    """Register a command whose errors become one line on stderr and the documented exit code: the one
    place where errors meet the user (``QuadstudyError``: its lines and code; an OS error: the path and
    what happened, 2; Ctrl-C: 130; anything else is a bug: one line, 3). ``--debug`` shows tracebacks."""

    @functools.wraps(function)
    def mapped(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except QuadstudyError as error:
            if _DEBUG["on"]:
                raise
            _fail(error.lines, error.exit_code)
        except (KeyboardInterrupt, Terminated) as cause:  # outside a run's own handling (nothing to count)
            if _DEBUG["on"]:
                raise
            _fail(["interrupted"], EXIT_SIGTERM if isinstance(cause, Terminated) else EXIT_SIGINT)
        except Exception as error:
            if _DEBUG["on"]:
                raise
            _fail(*_unexpected(error))

    return app.command(cls=_PlainHelpCommand)(mapped)


def _unexpected(error: Exception) -> tuple[list[str], int]:
    """One line, and the exit code, for an error no layer turned into a ``QuadstudyError``."""
    if isinstance(error, OSError):
        where = f"{shown(error.filename)}: " if error.filename else ""
        return [f"{where}{error.strerror or error}"], EXIT_BAD_INPUT
    return [
        f"internal error: {type(error).__name__}: {error} (a bug in quadstudy: rerun with --debug "
        "and report the traceback)"
    ], EXIT_INTERNAL


def _count(number: int, noun: str) -> str:
    return f"{number} {noun}" + ("" if number == 1 else "s")


def _max_file_size():
    return typer.Option(
        DEFAULT_MAX_FILE_BYTES,
        "--max-file-size",
        min=1,
        help="Refuse study files larger than this many bytes (and with more values than a tenth of it).",
    )


def _max_horizon():
    return typer.Option(
        machine_max_horizon(),
        "--max-horizon",
        min=1,
        help="Refuse MPC horizons beyond this (default: what half this machine's memory holds for one case).",
    )


def _load(study_file: str, limits=None, inputs: InputLimits = INPUT_LIMITS):
    from quadstudy.study.definition import StudyError, StudyLimitError, load_study
    from quadstudy.study.shipped import resolve

    try:
        return load_study(resolve(study_file), limits or HARD_LIMITS, inputs)
    except StudyLimitError as error:
        _fail(
            error.lines
            if error.hard
            else [*error.lines, "nothing was run: raise the limit, or run with --yes"]
        )
    except StudyError as error:
        _fail(error.lines)


@command
def run(
    study_file: str = typer.Argument(..., help=STUDY_HELP, metavar="STUDY"),
    backend: str | None = typer.Option(
        None,
        "--backend",
        metavar=f"[{'|'.join(REGISTRY)}]",
        help="QP backend for every MPC case (default: each case's own).",
    ),
    out: Path = typer.Option(Path("results"), "--out", help="Results root; outputs go to OUT/<study>/."),
    resume: bool = typer.Option(
        False,
        "--resume",
        metavar=FLAG,
        help="Keep the cases whose logs exist for "
        "the same case definition (content hash) and did not fail; run the others.",
    ),
    jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Worker processes (local executor)."),
    executor: str = typer.Option(
        "local", "--executor", metavar="[local|dask]", help="local (this machine, --jobs processes) or dask."
    ),
    scheduler: str | None = typer.Option(
        None,
        "--scheduler",
        metavar="ADDRESS",
        help="Dask scheduler address (--executor dask), e.g. tcp://10.0.0.5:8786.",
    ),
    yes: bool = typer.Option(
        False, "--yes", metavar=FLAG, help="Run a study beyond --max-cases / --max-steps."
    ),
    max_cases: int = typer.Option(
        DEFAULT_MAX_CASES, "--max-cases", min=1, help="Refuse studies with more cases."
    ),
    max_steps: int = typer.Option(
        DEFAULT_MAX_STEPS,
        "--max-steps",
        min=1,
        help="Refuse studies with more simulated steps (samples summed over cases).",
    ),
    max_file_size: int = _max_file_size(),
    max_horizon: int = _max_horizon(),
) -> None:
    """Run every case of a study: one MCAP log per case and summary.csv under OUT/<study>/."""
    from quadstudy.backends import BackendError, backend_class
    from quadstudy.run.executors import EXECUTORS, start_workers, stop_started_workers

    if backend is not None:
        if backend not in REGISTRY:
            _fail([f"--backend: unknown backend {backend!r}; registered: {', '.join(REGISTRY)}"])
        try:
            backend_class(backend)
        except BackendError as error:
            raise BackendError([f"--backend: {line}" for line in error.lines]) from None
    if executor not in EXECUTORS:
        _fail([f"--executor: unknown executor {executor!r}; one of {', '.join(EXECUTORS)}"])
    if scheduler is not None and executor != "dask":
        _fail(["--scheduler: only with --executor dask"])
    try:  # (an interrupt while the workers are spawned ends those spawned too)
        # the workers' start-up runs while the study is read (no more than the cores: --jobs beyond
        # them, or beyond the study's cases, is for the run to size once the study is known)
        if executor == "local" and 1 < jobs <= (os.cpu_count() or 1):
            from quadstudy.run.runner import warm_up

            start_workers(jobs, warm_up)
        study = _load(
            study_file, None if yes else Limits(max_cases, max_steps), InputLimits(max_file_size, max_horizon)
        )
        from quadstudy.results.layout import SUMMARY_FILE
        from quadstudy.run.runner import RunOptions, total_fallback_steps

        options = RunOptions.for_study(
            study, backend=backend, jobs=jobs, executor=executor, scheduler=scheduler, resume=resume
        )
        from quadstudy.run.stop import sigterm_raises

        with sigterm_raises():
            outcomes = _run_with_progress(study, out, options)
        for note in options.notes:
            typer.echo(f"note: {note}", err=True)
        for outcome in outcomes:
            if outcome.status != "ok":
                note = "" if outcome.expected else " (unexpected)"
                typer.echo(f"{outcome.case_id}: {outcome.status}{note}: {outcome.message}", err=True)
        counts = {
            status: sum(o.status == status for o in outcomes)
            for status in ("ok", "diverged", "lost", "failed")
        }
        unexpected = sum(not o.expected for o in outcomes)
        steps, with_fallback = total_fallback_steps(outcomes)
        reused = sum(o.reused for o in outcomes)
        typer.echo(
            f"{_count(len(outcomes), 'case')}: {counts['ok']} ok, {counts['diverged']} diverged, "
            + (f"{counts['lost']} lost, " if counts["lost"] else "")
            + f"{counts['failed']} failed"
            f" ({unexpected} unexpected); {steps} QP fallback steps in {with_fallback} cases"
            + (f"; {reused} reused" if resume else "")
            + f" -> {out / study.name / SUMMARY_FILE}"
        )
        if unexpected:
            raise typer.Exit(EXIT_CASE_FAILED)
    finally:
        stop_started_workers()


def _run_with_progress(study, out: Path, options):
    import sys

    from quadstudy.run.runner import run_study

    if not sys.stderr.isatty():
        return run_study(study, out, options=options)
    # Progress in simulated steps, not cases: a 60 s case is 12 times a 5 s one, so the ETA holds
    # better on studies that mix them.
    samples = {case.id: case.samples for case in study.cases}
    with typer.progressbar(length=study.steps, label=study.name, file=sys.stderr) as bar:
        return run_study(
            study, out, on_case=lambda outcome: bar.update(samples[outcome.case_id]), options=options
        )


@command
def validate(
    study_file: str = typer.Argument(..., help=STUDY_HELP, metavar="STUDY"),
    max_cases: int = typer.Option(DEFAULT_MAX_CASES, "--max-cases", min=1, help="The limit run will apply."),
    max_steps: int = typer.Option(DEFAULT_MAX_STEPS, "--max-steps", min=1, help="The limit run will apply."),
    max_file_size: int = _max_file_size(),
    max_horizon: int = _max_horizon(),
) -> None:
    """Check a study file without running it (exit 2 and one line per problem if it is invalid)."""
    study = _load(study_file, inputs=InputLimits(max_file_size, max_horizon))
    typer.echo(
        f"{study_file}: ok, study {study.name!r}, {_count(len(study.cases), 'case')}, "
        f"{_count(study.steps, 'step')}"
    )
    for line in study.advisories():
        typer.echo(f"note: {line}", err=True)
    for line in Limits(max_cases, max_steps).problems(study_file, len(study.cases), study.steps):
        typer.echo(f"note: {line}: quadstudy run needs --yes", err=True)


@command
def schema() -> None:
    """Print the JSON Schema of study files (for editors: completion and checks while typing)."""
    import json

    from quadstudy.study.definition import json_schema

    typer.echo(json.dumps(json_schema(), indent=2))


#: report.FORMATS and report.study_tables.STATS (a test checks), without importing the report here.
ReportFormat = Literal["markdown", "csv", "latex", "json", "html"]
Stat = Literal["mean", "std", "min", "max", "count"]


@command
def report(
    results: Path = typer.Option(
        Path("results"),
        "--results",
        help="A results root (one folder per study with summary.csv) or one study folder.",
    ),
    format: ReportFormat = typer.Option(
        "markdown", "--format", help="html: one self-contained page with the figures (needs matplotlib)."
    ),
    out: Path | None = typer.Option(None, "--out", help="Write to FILE instead of standard output."),
    pivot: str | None = typer.Option(
        None,
        "--pivot",
        metavar="ROWS,COLUMNS",
        help="Per study: one metric over two axes, e.g. horizon,mass (needs --metric); "
        "cases differing only by seed share a cell.",
    ),
    metric: str | None = typer.Option(
        None,
        "--metric",
        metavar="NAME",
        help="The metric of --pivot: a summary column such as rmse_norm, rise_time_s, max_abs_u.",
    ),
    stat: Stat = typer.Option("mean", "--stat", help="What a --pivot cell shows, over its ok cases."),
    compare: str | None = typer.Option(
        None,
        "--compare",
        metavar="AXIS=A,B",
        help="Per study: (B - A) / |A| of every metric, e.g. controller=pid,mpc.",
    ),
    jobs: int = typer.Option(
        1, "--jobs", "-j", min=1, help="--format html: worker processes drawing the page's figures."
    ),
) -> None:
    """The paper's Tables 1-4 beside ours, disturbance and stability summaries, and every study's own
    table, from run's results (no simulation). With --pivot or --compare: only those tables."""
    from quadstudy.report import TableRequest, build_report, render

    if format == "html" and (pivot or compare):
        _fail(["--format html: the page holds every table; --pivot and --compare are for the text formats"])
    if format == "html" and out is None and _stdout_is_terminal():
        _fail(
            [
                "--format html: the page (megabytes, figures inline) is not for a terminal; give --out "
                "report.html"
            ]
        )
    if out is not None:
        from quadstudy.results.folder import check_output_file

        check_output_file(out, "--out")
    reports = build_report(results, TableRequest(pivot, metric, stat, compare))
    text = _html_page(reports, results, jobs) if format == "html" else render(reports, format)
    if out is None:
        typer.echo(text, nl=False)
    else:
        from quadstudy.results.atomic import write_atomic

        write_atomic(out, text)
        typer.echo(f"wrote {out}", err=True)


def _stdout_is_terminal() -> bool:
    """Whether standard output is a terminal (not a pipe or file)."""
    import sys

    return sys.stdout.isatty()


def _html_page(reports, results: Path, jobs: int) -> str:
    """The report page, with the figures ``quadstudy plot`` draws for ``results`` (into a scratch folder,
    by ``jobs`` worker processes)."""
    import tempfile

    from quadstudy.report.html import FigureSet, html_page

    plot_results = _plotting()
    with tempfile.TemporaryDirectory(prefix="quadstudy-report-") as scratch:
        try:
            drawn = plot_results(results, Path(scratch), "png", jobs=jobs)
        except ValueError as error:  # no case logs: a page of tables only, saying so
            typer.echo(f"note: no figures: {error}", err=True)
            drawn = []
        figures = [
            FigureSet.read(plot.folder.name, plot.written, plot.out_dir, plot.stability_rows)
            for plot in drawn
        ]
    return html_page(reports, figures, str(results))


def _plotting():
    """``plots.plot_results``, or a clear exit when matplotlib is not installed."""
    try:
        from quadstudy.plots import plot_results
    except ModuleNotFoundError as error:
        if error.name != "matplotlib":
            raise
        _fail(["quadstudy plot needs matplotlib: pip install '.[plot]' in the quadstudy checkout"])
    return plot_results


@command
def plot(
    results: Path = typer.Option(
        Path("results"), "--results", help="A study folder, or a folder of study folders."
    ),
    out: Path | None = typer.Option(
        None,
        "--out",
        help="Figure folder (OUT/<study>/ for several studies); default <study folder>/figures.",
    ),
    fmt: str = typer.Option("png", "--format", metavar="[png|svg|pdf]", help="The figures' file format."),
    only: str | None = typer.Option(
        None,
        "--only",
        metavar="GROUPS",
        help="Comma-separated: paper (figs. 2-10), cases (per-case figures), "
        "stability (overview and table); default all.",
    ),
    cases: str | None = typer.Option(
        None,
        "--cases",
        metavar="GLOB",
        help="Read only the cases whose id matches, e.g. 'stability-*-N10'; "
        "every figure is drawn from those.",
    ),
    jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Worker processes drawing the figures."),
) -> None:
    """Regenerate the paper's figures, per-case plots and the stability table from the MCAP logs."""
    plot_results = _plotting()
    from quadstudy.analysis.stability import verdict_counts

    groups = [group.strip() for group in only.split(",") if group.strip()] if only is not None else None
    try:
        with _figure_progress() as progress:
            reports = plot_results(results, out, fmt, only=groups, cases=cases, jobs=jobs, progress=progress)
    except ValueError as error:
        _fail([str(error)])
    for report in reports:
        for line in report.skipped:
            typer.echo(f"{report.folder.name}: skipped {line}", err=True)
        counts = ", ".join(f"{n} {verdict}" for verdict, n in verdict_counts(report.stability_rows).items())
        typer.echo(
            f"{report.folder.name}: {len(report.written)} files -> {report.out_dir}"
            + (f"; stability of {len(report.stability_rows)} MPC cases: {counts}" if counts else "")
        )


@contextlib.contextmanager
def _figure_progress():
    """A progress callback (done, total) drawing a bar on a terminal's stderr; None elsewhere."""
    import sys

    if not sys.stderr.isatty():
        yield None
        return
    bars = []

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(typer.progressbar(length=total, label="figures", file=sys.stderr).__enter__())
        bars[0].update(done - bars[0].pos)

    try:
        yield progress
    finally:
        if bars:
            bars[0].__exit__(None, None, None)


@command
def bench(
    horizons: str = typer.Option(
        "5,10,20,40", "--horizons", metavar="N,N,...", help="Comma-separated horizons N."
    ),
    backends: str | None = typer.Option(
        None,
        "--backends",
        metavar="NAME,NAME,...",
        help="Comma-separated backends (default: every "
        "installed one); cvxpy:SOLVER picks cvxpy's solver, e.g. cvxpy:OSQP; "
        "proxsuite-sparse: the MPC's sparse formulation; NAME-trajectory "
        "(e.g. proxsuite-trajectory): the trajectory-linearised MPC.",
    ),
    steps: int = typer.Option(100, "--steps", min=2, help="Closed-loop steps per run."),
    mass: float = typer.Option(
        20.0, "--mass", help="Mass (kg) of model and plant: 20 = Table 1, 2 = paper_match."
    ),
    json_file: Path | None = typer.Option(None, "--json", help="Also write the rows as JSON to FILE."),
    repeat: int = typer.Option(
        1, "--repeat", min=1, help="Runs per row; its times are the medians over them."
    ),
    max_horizon: int = _max_horizon(),
) -> None:
    """Time one closed-loop MPC step per backend and horizon on the 3-D path, beside the floor
    u = G x + f (the unconstrained MPC's gain)."""
    import json
    import sys

    from quadstudy.backends import BackendError, available_backends, backend_class
    from quadstudy.run.bench import format_table, run_bench, split_bench_name

    try:
        horizon_list = [int(text) for text in horizons.split(",") if text.strip()]
    except ValueError:
        _fail([f"--horizons: expected comma-separated integers, got {horizons!r}"])
    if not horizon_list or min(horizon_list) < 1:
        _fail([f"--horizons: expected positive integers, got {horizons!r}"])
    too_long = [
        problem for n in horizon_list if (problem := InputLimits(max_horizon=max_horizon).horizon_problem(n))
    ]
    if too_long:
        _fail([f"--horizons: {problem}" for problem in too_long])
    names = [name.strip() for name in backends.split(",")] if backends else available_backends()
    problems = []
    for name in names:
        try:  # unknown or not installed: the error names the registered ones or the install command
            backend, _, formulation = split_bench_name(name)
            backend_class(backend)
            if formulation == "sparse" and backend != "proxsuite":
                raise BackendError(f"the sparse formulation needs proxsuite, not {backend!r}")
        except BackendError as error:
            problems.append(f"--backends: {error}")
    from quadstudy.vehicle.params import MAX_PARAMETER

    if not 0 < mass < math.inf:  # (NaN fails it too)
        problems.append(f"--mass: expected a positive number of kg, got {mass!r}")
    elif mass > MAX_PARAMETER:  # a study file's bound (vehicle/params.py)
        problems.append(f"--mass: at most {MAX_PARAMETER:g} kg, got {mass!r}")
    if problems:
        _fail(problems)
    if json_file is not None:  # before the benchmark, not after minutes of it
        from quadstudy.results.folder import check_output_file

        check_output_file(json_file, "--json")
    rows = run_bench(
        names,
        horizon_list,
        steps,
        mass,
        on_row=lambda row: typer.echo(
            f"{row['backend']} N={row['N']}: median {row['median_us']:.1f} us", err=True
        ),
        repeats=repeat,
    )
    sys.stdout.write(format_table(rows))
    if json_file is not None:
        from quadstudy.results.atomic import write_atomic

        write_atomic(json_file, json.dumps(rows, indent=2) + "\n")
        typer.echo(f"wrote {json_file}", err=True)


@command
def init(
    directory: Path = typer.Argument(..., help="Where to copy the shipped studies (made if needed)."),
) -> None:
    """Copy the shipped studies (the paper's and studies/examples/) into DIRECTORY, to run or edit them."""
    from quadstudy.study.shipped import copy_shipped

    written = copy_shipped(directory)
    studies = sorted(path.stem for path in written if path.suffix == ".yaml")
    typer.echo(
        f"{_count(len(written), 'file')} -> {directory} (studies: {', '.join(studies)}); "
        f"run one with: quadstudy run {directory / 'examples' / 'gusts.yaml'}"
    )


def main() -> None:
    app()
