"""Batch runs: --jobs, --resume (also after SIGKILL), Dask, limits, output paths.

Summaries are compared exactly (except ``summary.TIMING_COLUMNS``). The studies here use the PID,
an MPC without constraints (no QP) and MPCs on the cvxpy backend, whose numbers are reproducible to
the last bit from process to process; proxsuite's vectorised build is not (README, Determinism).
"""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pandas as pd
import pytest
import yaml
from crashing import double_or_die, double_or_raise_unpicklable, own_pid, worker_setup
from typer.testing import CliRunner

from quadstudy.analysis.summary import TIMING_COLUMNS
from quadstudy.backends import REGISTRY
from quadstudy.cli import app
from quadstudy.results.mcaplog import read_case_log, read_metadata, to_trajectory
from quadstudy.run import executors, runner
from quadstudy.run.runner import RUN_RECORD, case_log_path, compute_case, reusable_outcome
from quadstudy.study.case import CaseSpec
from quadstudy.study.definition import load_study

REPO = Path(__file__).resolve().parents[1]

BATCH = """
    study: batch
    base:
      duration: 2.0
      parameters: {mass: 2.0}
      reference: {kind: hover, position: [0.0, 0.0, 1.0]}
      initial_state: {z: 1.0, theta: 0.05, q: 2.0}
      noise: {std: 0.002}
      divergence_limit: 10.0
    matrix:
      controller:
        - {kind: mpc, horizon: 4, label: lqr, input_bound: null, angle_bounds: null}
        - {kind: mpc, horizon: 4, label: boxed, backend: cvxpy, input_bound: 2.0}
        - {kind: mpc, horizon: 4, label: soft, backend: cvxpy, angle_bounds: [0.02, 0.02, 0.02], fallback: soft}
        - {kind: pid, label: runaway, kp: 0.0, kd: 0.0}
      disturbance:
        - {label: calm}
        - label: push
          forces: [{kind: pulse, start: 0.4, end: 1.0, direction: x, magnitude: 0.3, units: weight}]
"""
#: 24 quick deterministic cases on the nonlinear plant, for the kill test.
MANY = """
    study: many
    base:
      duration: 6.0
      parameters: {mass: 2.0}
      reference: {kind: hover, position: [0, 0, 1]}
      plant: nonlinear
      noise: {std: 0.001}
    matrix:
      controller: [{kind: pid}, {kind: mpc, horizon: 3, label: mpc, input_bound: null, angle_bounds: null}]
      seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
"""


def write(tmp_path, text, name="study.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def run(*args):
    return CliRunner().invoke(app, ["run", *map(str, args)])


def summary(folder: Path) -> pd.DataFrame:
    return pd.read_csv(folder / "summary.csv").drop(columns=list(TIMING_COLUMNS))


def assert_same_summary(a: Path, b: Path) -> None:
    pd.testing.assert_frame_equal(summary(a), summary(b), check_exact=True)


def assert_logs_complete(folder: Path, case_ids) -> None:
    """Every case has a readable log (CRCs checked) that rebuilds its trajectory; no temporaries."""
    assert sorted(p.name for p in folder.iterdir() if p.name.startswith(".")) == []
    for case_id in case_ids:
        log = read_case_log(folder / f"{case_id}.mcap")
        samples = to_trajectory(log).samples
        assert log.case_id == case_id and (
            samples == CaseSpec.model_validate(log.definition).samples or log.status == "diverged"
        )


def test_a_study_with_infeasible_and_diverging_cases_completes_and_counts_them(tmp_path):
    result = run(write(tmp_path, BATCH), "--out", tmp_path / "out")
    assert result.exit_code == 1  # the runaway PID diverges without may_diverge
    table = summary(tmp_path / "out" / "batch").set_index("case_id")
    assert (table.status == "diverged").sum() == 2 and (table.status == "ok").sum() == 6
    assert table.loc["batch-soft-calm", "n_soft"] > 0 and table.loc["batch-soft-calm", "status"] == "ok"
    assert table.fallback_steps.sum() == table.n_soft.sum()
    assert "8 cases: 6 ok, 2 diverged, 0 failed (2 unexpected)" in result.output
    assert f"{table.fallback_steps.sum()} QP fallback steps in 2 cases" in result.output


def test_jobs_2_gives_the_summary_of_jobs_1(tmp_path):
    study = write(tmp_path, BATCH)
    one, two = tmp_path / "one", tmp_path / "two"
    assert run(study, "--out", one).exit_code == 1
    assert run(study, "--out", two, "--jobs", "2").exit_code == 1
    assert_same_summary(one / "batch", two / "batch")
    assert_logs_complete(two / "batch", summary(one / "batch").case_id)


@pytest.mark.parametrize("jobs", ["1", "2"])  # the logs checked here, or by the workers
def test_resume_reuses_unchanged_cases_and_reruns_changed_broken_and_failed_ones(tmp_path, jobs):
    study, out = write(tmp_path, BATCH), tmp_path / "out"
    run(study, "--out", out)
    folder = out / "batch"
    assert "8 reused" in run(study, "--out", out, "--resume", "--jobs", jobs).output
    # a changed definition under the same id, a truncated log, a log of a failed case: all rerun
    write(
        tmp_path,
        BATCH.replace(
            "label: boxed, backend: cvxpy, input_bound: 2.0", "label: boxed, backend: cvxpy, input_bound: 1.5"
        ),
    )
    (folder / "batch-lqr-calm.mcap").write_bytes((folder / "batch-lqr-calm.mcap").read_bytes()[:500])
    before = {p.name: p.stat().st_mtime_ns for p in folder.glob("*.mcap")}
    result = run(study, "--out", out, "--resume", "--jobs", jobs)
    assert "5 reused" in result.output, result.output
    rerun = {p.name for p in folder.glob("*.mcap") if p.stat().st_mtime_ns != before[p.name]}
    assert rerun == {"batch-boxed-calm.mcap", "batch-boxed-push.mcap", "batch-lqr-calm.mcap"}
    fresh = tmp_path / "fresh"
    run(study, "--out", fresh)
    assert_same_summary(folder, fresh / "batch")
    changed = load_study(study).cases[2]
    assert read_metadata(folder / "batch-boxed-calm.mcap")[RUN_RECORD]["case_hash"] == changed.content_hash()


def test_a_run_killed_mid_way_resumes_to_the_summary_of_an_uninterrupted_run(tmp_path):
    # more cases than one commit batch holds (64), so that the kill lands mid-run
    seeds = ", ".join(str(seed) for seed in range(40))
    many = MANY.replace("seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]", f"seed: [{seeds}]")
    study, out = write(tmp_path, many), tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "quadstudy", "run", str(study), "--out", str(out)]
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    folder, deadline = out / "many", time.monotonic() + 60
    while len(list(folder.glob("*.mcap"))) < 4 and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.005)
    process.send_signal(signal.SIGKILL)
    process.wait()
    written = len(list(folder.glob("*.mcap")))
    assert 4 <= written < 80 and not (folder / "summary.csv").exists(), "the kill must land mid-run"
    resumed = subprocess.run([*command, "--resume"], env=env, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{written} reused" in resumed.stdout
    assert run(study, "--out", tmp_path / "whole").exit_code == 0
    assert_same_summary(folder, tmp_path / "whole" / "many")
    assert_logs_complete(folder, summary(folder).case_id)


def test_a_dask_cluster_run_equals_the_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    study = write(tmp_path, BATCH)
    run(study, "--out", tmp_path / "local")
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        result = run(
            study, "--out", tmp_path / "dask", "--executor", "dask", "--scheduler", cluster.scheduler_address
        )
    assert result.exit_code == 1, result.output  # the same two unexpected divergences
    assert_same_summary(tmp_path / "local" / "batch", tmp_path / "dask" / "batch")
    assert_logs_complete(tmp_path / "dask" / "batch", summary(tmp_path / "local" / "batch").case_id)


def test_executor_options_are_checked_before_anything_runs(tmp_path, monkeypatch):
    study = write(tmp_path, BATCH)
    out = tmp_path / "out"
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT", 0.5)
    for args, message in [
        (["--executor", "spark"], "--executor: unknown executor 'spark'; one of local, dask"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler: only with --executor dask"),
        (["--executor", "dask"], "--executor dask needs --scheduler ADDRESS"),
        (
            ["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9"],
            "--scheduler: no Dask scheduler answers at",
        ),
    ]:
        result = run(study, "--out", out, *args)
        assert result.exit_code == 2 and message in result.output, (args, result.output)
        assert not out.exists()


def test_limits_refuse_large_studies_unless_told_yes(tmp_path):
    study, out = write(tmp_path, BATCH), tmp_path / "out"
    result = run(study, "--out", out, "--max-cases", "5")
    assert (
        result.exit_code == 2
        and "expands to 8 cases, more than the limit of 5 (--max-cases)" in result.output
    )
    result = run(study, "--out", out, "--max-steps", "50")
    assert (
        result.exit_code == 2 and "expands to 88 simulated steps, more than the limit of 50" in result.output
    )
    assert not out.exists()
    assert run(study, "--out", out, "--max-cases", "5", "--yes").exit_code == 1  # ran: the runaway diverges
    validate = CliRunner().invoke(app, ["validate", str(study), "--max-cases", "5"])
    assert validate.exit_code == 0 and "quadstudy run needs --yes" in validate.output


def test_a_huge_matrix_is_refused_before_it_is_expanded(tmp_path):
    seeds = list(range(1000))
    started = time.monotonic()
    result = run(
        write(tmp_path, f"study: huge\nmatrix:\n  seed: {seeds}\n  horizon: {seeds[1:]}\n"),
        "--out",
        tmp_path / "out",
    )
    assert (
        result.exit_code == 2
        and "expands to up to 999000 cases, more than the limit of 10000" in result.output
    )
    result = run(
        write(
            tmp_path, f"study: hugest\nmatrix:\n  seed: {seeds}\n  horizon: {seeds[1:301]}\n", "hugest.yaml"
        ),
        "--out",
        tmp_path / "out",
        "--yes",
    )  # even --yes: above the hard limit
    assert (
        result.exit_code == 2
        and "expands to up to 300000 cases, more than the hard limit of 200000" in result.output
    )
    assert time.monotonic() - started < 5 and not (tmp_path / "out").exists()


def test_output_paths_stay_in_the_study_folder(tmp_path):
    assert case_log_path(tmp_path, "study-a.b-N3") == tmp_path / "study-a.b-N3.mcap"
    for bad in ("../x", "a/b", ".hidden", "/abs", ".."):
        with pytest.raises(ValueError, match="not a plain file name"):
            case_log_path(tmp_path, bad)


@pytest.mark.parametrize("count", [16, 64])  # one item per task; four per task
def test_a_worker_that_dies_loses_only_the_case_that_killed_it(count):
    """The items in flight with the one that kills its worker run again, each alone, in a new pool:
    only that one comes back as WorkerDied, and the rest of the items run."""
    items = list(range(count))
    assert executors.chunk_size(count, 2) == count // 16
    results = dict(executors.processes(double_or_die, items, jobs=2))
    assert sorted(results) == items
    assert isinstance(results[3], executors.WorkerDied)
    assert {i: results[i] for i in items if i != 3} == {i: 2 * i for i in items if i != 3}


def test_a_case_raising_what_cannot_be_pickled_fails_alone():
    """Cases go to workers several per task: one item's exception that cannot travel back (pickled)
    must not fail the other items of its task."""
    items = list(range(32))
    assert executors.chunk_size(len(items), 2) > 1
    results = dict(executors.processes(double_or_raise_unpicklable, items, jobs=2))
    assert {i: results[i] for i in items if i != 3} == {i: 2 * i for i in items if i != 3}
    assert isinstance(results[3], Exception) and "boom" in str(results[3])


def test_a_pool_that_breaks_between_submissions_loses_no_unsent_item(monkeypatch):
    """The pool can break (a worker dies) after one item is sent and before the next: submit raises
    BrokenProcessPool then, and that item must run on the new pool, not vanish (CI saw this race)."""
    real_submit, calls = ProcessPoolExecutor.submit, []

    def submit_breaking_once(pool, function, item):
        calls.append(item)
        if len(calls) == 3:
            raise BrokenProcessPool("a worker died")
        return real_submit(pool, function, item)

    monkeypatch.setattr(ProcessPoolExecutor, "submit", submit_breaking_once)
    results = dict(executors.processes(abs, [-i for i in range(8)], jobs=1))
    assert results == {i: i for i in range(8)}


@pytest.mark.skipif(sys.platform != "linux", reason="workers fork on Linux only")
def test_workers_fork_while_this_process_runs_one_thread_and_spawn_beside_another(monkeypatch):
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    assert executors._start_method().get_start_method() == "fork"
    monkeypatch.undo()
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert executors._start_method().get_start_method() == "spawn"
    finally:
        stop.set()
        other.join()


@pytest.mark.parametrize("method", ["fork", "spawn"] if sys.platform == "linux" else ["spawn"])
@pytest.mark.parametrize("environment", [{}, {"OMP_NUM_THREADS": "2"}])
def test_workers_start_alike_forked_or_spawned(monkeypatch, method, environment):
    """Whichever way a worker starts: SIGTERM's default action (a forked one inherits the run's
    handler, which raises ``Terminated``), SIGINT ignored, and its BLAS on one thread unless
    OPENBLAS_NUM_THREADS says otherwise (another library's variable does not count)."""
    import multiprocessing

    for name, value in environment.items():
        monkeypatch.setenv(name, value)
    monkeypatch.setattr(executors, "_start_method", lambda: multiprocessing.get_context(method))
    previous = signal.signal(signal.SIGTERM, lambda *_: None)
    try:
        results = dict(executors.processes(worker_setup, [0, 1], jobs=2))
    finally:
        signal.signal(signal.SIGTERM, previous)
    for default_term, ignores_interrupts, blas_threads in results.values():
        assert default_term and ignores_interrupts
        assert set(blas_threads) <= {1}


def test_workers_started_ahead_run_the_items_and_unused_ones_are_ended():
    """``start_workers`` spawns the pool that the next ``processes`` run of as many workers takes
    over (the items run in the processes that ran the warm-up); a pool no run takes is ended."""
    handler = signal.getsignal(signal.SIGINT)
    executors.start_workers(2, own_pid)
    assert signal.getsignal(signal.SIGINT) is handler  # ignored only while the workers were spawned
    started = set(executors._STARTED[2]._processes)  # the pids of the workers spawned
    ran_in = set(dict(executors.processes(own_pid, list(range(8)), jobs=2)).values())
    assert not executors._STARTED and len(started) == 2 and ran_in <= started
    executors.start_workers(2, own_pid)
    unused = list(executors._STARTED[2]._processes.values())
    executors.stop_started_workers()
    assert not executors._STARTED and unused and all(not process.is_alive() for process in unused)


def test_kept_workers_run_the_next_items_and_are_ended_after():
    """``processes(..., keep=True)`` (resume's checks) leaves its workers to the next run (the
    computing), which runs on them instead of starting others; ``stop_started_workers`` ends them."""
    first = set(dict(executors.processes(own_pid, list(range(8)), jobs=2, keep=True)).values())
    kept = list(executors._STARTED[2]._processes.values())
    assert {process.pid for process in kept} >= first and all(process.is_alive() for process in kept)
    second = set(dict(executors.processes(own_pid, list(range(8)), jobs=2)).values())
    assert second <= {process.pid for process in kept} and not executors._STARTED
    assert all(not process.is_alive() for process in kept)


def test_fewer_items_than_started_workers_run_on_them_and_one_case_ends_them(tmp_path):
    """A study of fewer cases than ``--jobs`` runs on the workers spawned ahead (not on a second pool
    beside them, which doubled the processes sharing the cores); one case runs in this process, and
    the workers spawned ahead are ended before it, not after."""
    executors.start_workers(4, own_pid)
    started = set(executors._STARTED[4]._processes)
    ran_in = set(dict(executors.processes(own_pid, [0, 1, 2], jobs=3)).values())
    assert not executors._STARTED and ran_in <= started
    executors.start_workers(2, own_pid)
    spawned = list(executors._STARTED[2]._processes.values())
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(runner, "compute_case", lambda case: [process.is_alive() for process in spawned])
        [(_, alive)] = list(runner._results([None], runner.RunOptions(jobs=2), None))
    assert not executors._STARTED and spawned and not any(alive)


def test_an_interrupt_while_the_workers_are_spawned_ends_them(monkeypatch):
    """Ctrl-C as ``run --jobs`` spawns its workers (before the study is read) ends the pool started."""

    def interrupted(pool, function, *args):
        raise KeyboardInterrupt

    monkeypatch.setattr(ProcessPoolExecutor, "submit", interrupted)
    result = CliRunner().invoke(app, ["run", "studies/step_response.yaml", "--jobs", "2", "--out", "unused"])
    assert result.exit_code == 130 and not executors._STARTED


def test_schema_describes_study_files():
    import json

    result = CliRunner().invoke(app, ["schema"])
    assert result.exit_code == 0
    schema = json.loads(result.output)
    assert schema["$schema"].endswith("2020-12/schema") and schema["title"] == "quadstudy study file"
    assert schema["additionalProperties"] is False and schema["required"] == ["study"]
    assert {"study", "base", "matrix", "include", "overrides"} <= set(schema["properties"])
    objects = [d for d in schema["$defs"].values() if d.get("type") == "object"]
    assert objects and all(d.get("additionalProperties") is False for d in objects)
    mpc = schema["$defs"]["MPCSpec"]["properties"]
    assert mpc["backend"]["enum"] == list(REGISTRY) and "soft" in mpc["fallback"]["enum"]
    for path in (REPO / "studies").glob("*.yaml"):  # the shipped studies use the schema's top-level keys
        assert set(yaml.safe_load(path.read_text())) <= set(schema["properties"]), path.name


ONE_THREAD = """
from threadpoolctl import threadpool_info
from quadstudy.run.executors import single_threaded_blas
with single_threaded_blas():
    import scipy.linalg.blas  # as the MPC does with its first case, after the block started
    print(sorted({(pool["filepath"], pool["num_threads"]) for pool in threadpool_info() if pool["internal_api"] == "openblas"}))
"""


def test_single_threaded_blas_reaches_scipys_openblas_loaded_later():
    """--jobs 1 runs inside single_threaded_blas; the MPC loads scipy's BLAS only with its first case,
    and a limit set before a library loads does not reach it (a multi-threaded BLAS there made a
    sweep's --jobs 1 run 1.5x slower)."""
    import subprocess
    import sys

    env = {key: value for key, value in os.environ.items() if not key.endswith("_NUM_THREADS")}
    process = subprocess.run(
        [sys.executable, "-c", ONE_THREAD], capture_output=True, text=True, timeout=120, env=env
    )
    assert process.returncode == 0, process.stderr
    pools = eval(process.stdout.strip().splitlines()[-1])
    assert pools and all(threads == 1 for _, threads in pools), pools


@pytest.mark.parametrize("controller", [{"kind": "pid"}, {"kind": "mpc", "horizon": 5}])
def test_a_fresh_step_case_log_is_reused_as_it_is(tmp_path, controller):
    """A log just written is reused by --resume: its summary row is the one its data give (the rise and
    settling times interpolate the sample times, which the log keeps to the nanosecond)."""
    case = CaseSpec.model_validate(
        {
            "id": "step",
            "study": "test",
            "reference": {"kind": "step", "axis": "z", "value": 0.3},
            "controller": controller,
            "duration": 10.0,
        }
    )
    result = compute_case(case)
    case_log_path(tmp_path, case.id).write_bytes(result.log)
    notes = []
    assert reusable_outcome(case, tmp_path, notes) is not None, notes


def test_workers_are_spawned_ahead_only_up_to_the_cores(tmp_path, monkeypatch):
    """`run --jobs N` spawns its workers before reading the study only for N within the machine's
    cores: a huge --jobs (or one beyond the study's cases) is sized by the run, once the study is known."""
    started = []
    monkeypatch.setattr(executors, "start_workers", lambda jobs, warm_up: started.append(jobs))
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    study = write(tmp_path, "study: tiny\nbase: {duration: 0.4, controller: {kind: pid}}\n")
    assert run(study, "--out", tmp_path / "a", "--jobs", "100000").exit_code == 0
    assert run(study, "--out", tmp_path / "b", "--jobs", "2").exit_code == 0
    assert started == [2]
