"""The output side of a run: the study folder checked before the first case, exclusive temporaries,
group commit, write failures mid-run, --resume verifying logs whole, interrupts and dying processes.

Every fault ends in one line and its exit code, writes nothing outside OUT, leaves every log whole,
and --resume completes to the summary of an uninterrupted run.
"""

import ctypes
import errno
import multiprocessing
import os
import random
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest
from test_batch import (
    MANY,
    REPO,
    assert_logs_complete,
    assert_same_summary,
    run,
    summary,
    write,
)

from quadstudy import api
from quadstudy.results import atomic, commit
from quadstudy.results.atomic import OutputError, write_atomic
from quadstudy.results.check import DamagedLog, check_log
from quadstudy.results.commit import LogBatch
from quadstudy.run import executors, runner

SMALL = """
    study: small
    base:
      duration: 1.0
      parameters: {mass: 2.0}
      reference: {kind: hover, position: [0.0, 0.0, 1.0]}
      initial_state: {z: 1.0, theta: 0.05}
    matrix:
      controller:
        - {kind: pid}
        - {kind: mpc, horizon: 4, label: lqr, input_bound: null, angle_bounds: null}
        - {kind: mpc, horizon: 4, label: boxed, backend: cvxpy, input_bound: 2.0}
"""
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}


def one_line(result) -> str:
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    return lines[0]


def test_a_link_planted_at_the_temporary_name_is_refused_and_its_target_untouched(tmp_path, monkeypatch):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    monkeypatch.setattr(atomic.secrets, "token_hex", lambda n: "abcd")
    (tmp_path / f".out.txt.tmp-{os.getpid()}-abcd").symlink_to(victim)
    with pytest.raises(OutputError, match="exists already"):
        write_atomic(tmp_path / "out.txt", "data")
    assert victim.read_text() == "precious" and not (tmp_path / "out.txt").exists()


@pytest.mark.parametrize(
    "fault, expected",
    [
        ("out_file", "--out {out}: is a file, not a folder"),
        ("study_file", "{out}/small: is a file, not a folder"),
        ("study_link", "{out}/small: is a symbolic link"),
        ("summary_folder", "{out}/small/summary.csv: is a folder, where the run writes a file"),
        ("log_folder", "{out}/small/small-pid.mcap: is a folder, where the run writes a file"),
    ],
)
def test_the_output_side_is_checked_before_the_first_case(tmp_path, fault, expected):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    elsewhere.mkdir()
    if fault == "out_file":
        out.write_text("x")
    else:
        out.mkdir()
    if fault == "study_file":
        (out / "small").write_text("x")
    if fault == "study_link":
        (out / "small").symlink_to(elsewhere)
    if fault in ("summary_folder", "log_folder"):
        (out / "small" / ("summary.csv" if fault == "summary_folder" else "small-pid.mcap")).mkdir(
            parents=True
        )
    result = run(write(tmp_path, SMALL), "--out", out)
    assert result.exit_code == 2 and one_line(result).startswith(expected.format(out=out)), result.output
    assert list(elsewhere.iterdir()) == [] and not [p for p in out.rglob("*.mcap") if p.is_file()]


def test_a_folder_named_like_a_temporary_is_left_alone(tmp_path):
    out = tmp_path / "out"
    stray = out / "small" / ".small-pid.mcap.tmp-999999"
    stray.mkdir(parents=True)
    assert run(write(tmp_path, SMALL), "--out", out).exit_code == 0 and stray.is_dir()


def test_a_results_root_that_is_a_link_is_resolved(tmp_path):
    (tmp_path / "disk").mkdir()
    (tmp_path / "results").symlink_to(tmp_path / "disk")
    assert run(write(tmp_path, SMALL), "--out", tmp_path / "results").exit_code == 0
    assert (tmp_path / "disk" / "small" / "summary.csv").is_file()


def test_a_batch_commits_when_full_and_reports_logs_only_once_durable(tmp_path):
    durable = []
    with LogBatch(tmp_path, max_files=2, max_seconds=1e9) as batch:
        batch.add(tmp_path / "a.mcap", b"a", lambda: durable.append("a"))
        assert durable == [] and not (tmp_path / "a.mcap").exists()
        batch.add(tmp_path / "b.mcap", b"b", lambda: durable.append("b"))  # full: committed in a thread
        batch.add(tmp_path / "c.mcap", b"c", lambda: durable.append("c"))
        assert not (tmp_path / "c.mcap").exists()
        batch.commit()
        assert durable == ["a", "b", "c"] and (tmp_path / "b.mcap").read_bytes() == b"b"
        batch.add(tmp_path / "d.mcap", b"d", lambda: durable.append("d"))
    assert durable == ["a", "b", "c", "d"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "b.mcap", "c.mcap", "d.mcap"]


@pytest.mark.parametrize("syncfs", [True, False])
def test_a_batch_is_made_durable_by_one_syncfs_or_one_fsync_per_log(tmp_path, monkeypatch, syncfs):
    """Linux: one syncfs of the file system per batch (ext4 commits its journal on every fsync);
    elsewhere an fsync per log; the folder's fsync after the renames either way."""
    synced, fsynced = [], []
    real_fsync = os.fsync
    monkeypatch.setattr(commit, "_SYNCFS", (lambda fd: synced.append(fd) or 0) if syncfs else None)
    monkeypatch.setattr(commit, "_syncfs_trusted", lambda folder: True)
    monkeypatch.setattr(commit.os, "fsync", lambda fd: fsynced.append(fd) or real_fsync(fd))
    monkeypatch.setattr(atomic.os, "fsync", lambda fd: fsynced.append(fd) or real_fsync(fd))
    with LogBatch(tmp_path, max_files=3, max_seconds=1e9) as batch:
        for name in "abcdef":
            batch.add(tmp_path / f"{name}.mcap", name.encode(), lambda: None)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{name}.mcap" for name in "abcdef"]
    assert len(synced) == (2 if syncfs else 0)  # two batches of three
    assert len(fsynced) == (2 if syncfs else 8)  # the folder per batch (+ each log without syncfs)


def test_a_failed_syncfs_fails_its_batch_and_keeps_the_logs_before(tmp_path, monkeypatch):
    calls = []

    def syncfs(fd):
        calls.append(fd)
        if len(calls) == 2:
            ctypes.set_errno(errno.EIO)
            return -1
        return 0

    monkeypatch.setattr(commit, "_SYNCFS", syncfs)
    monkeypatch.setattr(commit, "_syncfs_trusted", lambda folder: True)
    batch = LogBatch(tmp_path, max_files=2, max_seconds=1e9)
    for name in "ab":
        batch.add(tmp_path / f"{name}.mcap", b"x", lambda: None)
    batch._collect()
    with pytest.raises(OutputError, match=f"{tmp_path}: Input/output error"):
        with batch:
            batch.add(tmp_path / "c.mcap", b"x", lambda: None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "b.mcap"]  # c's temporary removed


@pytest.mark.parametrize("refusal", [errno.ENOSYS, errno.EPERM])
def test_a_syncfs_refused_by_a_seccomp_filter_falls_back_to_an_fsync_per_log(tmp_path, monkeypatch, refusal):
    """A container or sandbox may forbid syncfs (ENOSYS or EPERM, whatever the data): each log is
    fsynced then, as where there is no syncfs, instead of every batch failing the run."""
    fsynced, real_fsync = [], os.fsync

    def forbidden(fd):
        ctypes.set_errno(refusal)
        return -1

    monkeypatch.setattr(commit, "_SYNCFS", forbidden)
    monkeypatch.setattr(commit, "_syncfs_trusted", lambda folder: True)
    monkeypatch.setattr(commit.os, "fsync", lambda fd: fsynced.append(fd) or real_fsync(fd))
    with LogBatch(tmp_path, max_files=2, max_seconds=1e9) as batch:
        for name in "abc":
            batch.add(tmp_path / f"{name}.mcap", name.encode(), lambda: None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "b.mcap", "c.mcap"]
    assert len(fsynced) == 3 + 2  # each log, and the folder once per batch


@pytest.mark.parametrize(
    ("release", "kind", "trusted"),
    [
        ("6.1.0-18-amd64", "ext4", True),
        ("5.8.0", "xfs", True),
        ("4.18.0-513.el8", "ext4", False),
        ("6.1.0", "fuse.sshfs", False),
        ("6.1.0", "nfs4", False),
        ("6.1.0", None, False),
    ],
)
def test_syncfs_is_trusted_only_on_local_file_systems_of_linux_5_8_on(monkeypatch, release, kind, trusted):
    """Before 5.8 syncfs reports no write-back error; FUSE and network file systems may not write out
    on syncfs what an fsync would: there each log is fsynced."""
    commit._syncfs_trusted.cache_clear()
    monkeypatch.setattr(commit.os, "uname", lambda: os.uname_result(("Linux", "host", release, "", "x86_64")))
    monkeypatch.setattr(commit, "_file_system_type", lambda path: kind)
    assert commit._syncfs_trusted("/some/folder") is trusted
    commit._syncfs_trusted.cache_clear()


def test_the_file_system_of_a_folder_is_its_deepest_mount_points(tmp_path, monkeypatch):
    mountinfo = tmp_path / "mountinfo"
    mountinfo.write_text(
        "22 1 0:21 / / rw - ext4 /dev/vda rw\n"
        "23 22 0:22 / /mnt/my\\040disk rw shared:1 - fuse.sshfs host: rw\n"
        "24 22 0:23 / /mnt/myd rw - xfs /dev/vdb rw\n"
    )
    real_path = Path

    monkeypatch.setattr(commit, "Path", lambda p: mountinfo if p == "/proc/self/mountinfo" else real_path(p))
    assert commit._file_system_type("/mnt/my disk/results") == "fuse.sshfs"
    assert commit._file_system_type("/mnt/myd/results") == "xfs"
    assert commit._file_system_type("/mnt/my") == "ext4"


def test_a_batch_commits_a_log_that_waited_max_seconds(tmp_path):
    now = [0.0]
    batch = LogBatch(tmp_path, max_files=100, max_seconds=1.0, clock=lambda: now[0])
    batch.add(tmp_path / "a.mcap", b"a", lambda: None)
    now[0] = 1.5
    batch.add(tmp_path / "b.mcap", b"b", lambda: None)
    batch._collect()  # the batch in flight
    assert (tmp_path / "a.mcap").exists() and (tmp_path / "b.mcap").exists()


def test_a_disk_full_mid_run_stops_in_one_line_and_resume_completes_it(tmp_path, monkeypatch):
    study, out = write(tmp_path, MANY), tmp_path / "out"
    real_write, calls = os.write, [0]

    def filling_write(fd, data):
        calls[0] += 1
        if calls[0] > 5:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(commit.os, "write", filling_write)
    result = run(study, "--out", out)
    line = one_line(result)
    assert result.exit_code == 2 and ": No space left on device; 5 of 24 cases written" in line, line
    assert line.endswith("fix it and rerun with --resume") and str(out / "many") in line
    assert len(summary(out / "many")) == 5
    assert_logs_complete(out / "many", summary(out / "many").case_id)
    monkeypatch.undo()
    assert "5 reused" in run(study, "--out", out, "--resume").output
    run(study, "--out", tmp_path / "whole")
    assert_same_summary(out / "many", tmp_path / "whole" / "many")


@pytest.mark.parametrize(
    "where, reason",
    [
        ("chunk", "the data section's CRC does not match"),
        ("summary", "the summary section's CRC does not match"),
    ],
)
def test_resume_reruns_a_log_with_a_flipped_byte_and_says_so(tmp_path, where, reason):
    study, out = write(tmp_path, SMALL), tmp_path / "out"
    run(study, "--out", out)
    log = out / "small" / "small-lqr.mcap"
    data = bytearray(log.read_bytes())
    summary_start = int.from_bytes(data[-28:-20], "little")  # the footer's first field
    data[1000 if where == "chunk" else summary_start + 100] ^= 0xFF
    log.write_bytes(bytes(data))
    with pytest.raises(DamagedLog, match=re.escape(reason)):
        check_log(log)
    result = run(study, "--out", out, "--resume")
    assert result.exit_code == 0 and "2 reused" in result.output
    assert f"note: small-lqr.mcap: not reused, {reason}" in result.output
    check_log(log)


def test_resume_checked_in_the_workers_names_the_damaged_logs_and_gives_the_same_summary(tmp_path):
    """With ``--jobs``, the workers check the logs (``runner.check_case``): the damaged ones are named
    (in the study's order), run again, and the summary is the run's own again."""
    study, out = write(tmp_path, MANY), tmp_path / "out"
    run(study, "--out", out, "--jobs", "2")
    folder = out / "many"
    written = summary(folder)
    ids = list(written.case_id)
    for case_id in (ids[20], ids[3]):
        log = folder / f"{case_id}.mcap"
        log.write_bytes(log.read_bytes()[:-100])
    result = run(study, "--out", out, "--resume", "--jobs", "2")
    notes = [line for line in result.output.splitlines() if "not reused" in line]
    assert [note.split(":")[1].strip() for note in notes] == [f"{ids[3]}.mcap", f"{ids[20]}.mcap"], notes
    assert result.exit_code == 0 and f"{len(ids) - 2} reused" in result.output
    pd.testing.assert_frame_equal(summary(folder), written, check_exact=True)


def forked_workers_only(monkeypatch):
    """Every pool forked, so that its workers see the test's patch: also the pool that replaces one
    whose worker died, which the run would spawn while the dead pool's threads are still ending."""
    if sys.platform != "linux":
        pytest.skip("forked workers: Linux")
    monkeypatch.setattr(executors, "_start_method", lambda: multiprocessing.get_context("fork"))


def test_resume_at_jobs_2_checks_the_logs_in_the_workers(tmp_path, monkeypatch):
    forked_workers_only(monkeypatch)
    study, out = write(tmp_path, MANY), tmp_path / "out"
    run(study, "--out", out, "--jobs", "2")
    real = runner.reusable_outcome

    def reporting(case, out_dir, notes=None):  # runs where the check runs (forked: patched there too)
        notes.append(f"checked in process {os.getpid()}")
        return real(case, out_dir, notes)

    monkeypatch.setattr(runner, "reusable_outcome", reporting)
    results = api.run_study(study, out, jobs=2, resume=True)
    where = [int(note.split()[-1]) for note in results.notes if note.startswith("checked in process")]
    assert len(where) == 24 and os.getpid() not in where and len(set(where)) == 2
    assert all(outcome.reused for outcome in results.outcomes)
    assert not executors._STARTED and not multiprocessing.active_children()


def test_a_worker_dying_on_a_log_check_runs_that_case_and_reuses_the_others(tmp_path, monkeypatch):
    forked_workers_only(monkeypatch)
    study, out = write(tmp_path, MANY), tmp_path / "out"
    run(study, "--out", out, "--jobs", "2")
    victim, parent, real = "many-mpc-s5", os.getpid(), runner.reusable_outcome

    def dying(case, out_dir, notes=None):  # a log whose reading kills the worker process
        if case.id == victim and os.getpid() != parent:
            os._exit(13)
        return real(case, out_dir, notes)

    monkeypatch.setattr(runner, "reusable_outcome", dying)
    results = api.run_study(study, out, jobs=2, resume=True)
    fresh = {outcome.case_id for outcome in results.outcomes if not outcome.reused}
    assert fresh == {victim} and all(outcome.status == "ok" for outcome in results.outcomes)
    assert not multiprocessing.active_children()


def test_resume_notes_come_in_study_order_whatever_order_the_checks_end_in(tmp_path, monkeypatch):
    study, out = write(tmp_path, MANY), tmp_path / "out"
    run(study, "--out", out)
    folder = out / "many"
    ids = list(summary(folder).case_id)
    for case_id in (ids[3], ids[20]):
        log = folder / f"{case_id}.mcap"
        log.write_bytes(log.read_bytes()[:-100])
    in_order = executors.processes

    def last_first(function, items, jobs, keep=False):
        yield from list(in_order(function, items, jobs, keep))[::-1]

    monkeypatch.setattr(executors, "processes", last_first)
    result = run(study, "--out", out, "--resume", "--jobs", "2")
    named = [line.split(":")[1].strip() for line in result.output.splitlines() if "not reused" in line]
    assert named == [f"{ids[3]}.mcap", f"{ids[20]}.mcap"], result.output


def test_an_io_error_while_a_worker_checks_a_log_stops_the_resume_and_keeps_the_log(tmp_path):
    """A log that cannot be read (EIO) stops ``--resume --jobs 2`` with its path and the error (exit 2),
    as in one process, instead of becoming a failed case whose empty log replaces the good one."""
    study, out = write(tmp_path, SMALL), tmp_path / "out"
    run(study, "--out", out)
    log = out / "small" / "small-lqr.mcap"
    whole = log.read_bytes()
    script = textwrap.dedent(
        f"""
        import pathlib, sys
        real = pathlib.Path.is_file

        def is_file(path):  # the disk fails reading this log (in the forked workers too)
            if path.name == "small-lqr.mcap":
                raise OSError(5, "Input/output error", str(path))
            return real(path)

        pathlib.Path.is_file = is_file
        sys.argv = ["quadstudy", "run", {str(study)!r}, "--out", {str(out)!r}, "--resume", "--jobs", "2"]
        from quadstudy.entry import main

        main()
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=ENV, timeout=120
    )
    assert done.returncode == 2 and done.stderr == f"{log}: Input/output error\n", done.stderr
    assert log.read_bytes() == whole


def test_a_log_cut_short_anywhere_or_with_any_byte_flipped_is_damaged(tmp_path):
    """Every byte of a log is under a CRC or a literal check (docs/failure-modes.md)."""
    study, out = write(tmp_path, SMALL), tmp_path / "out"
    run(study, "--out", out)
    log = out / "small" / "small-lqr.mcap"
    whole = log.read_bytes()
    for cut in range(0, len(whole), 97):
        log.write_bytes(whole[:cut])
        with pytest.raises(DamagedLog):
            check_log(log)
    for flipped in range(0, len(whole), 89):
        data = bytearray(whole)
        data[flipped] ^= 0x10
        log.write_bytes(bytes(data))
        with pytest.raises(DamagedLog):
            check_log(log)


def test_resume_reruns_a_log_whose_summary_row_disagrees_with_its_data(tmp_path):
    from quadstudy.results.mcaplog import (
        read_case_log,
        read_metadata,
        to_trajectory,
        write_case_log,
    )
    from quadstudy.run.runner import RUN_RECORD

    study, out = write(tmp_path, SMALL), tmp_path / "out"
    run(study, "--out", out)
    path = out / "small" / "small-pid.mcap"
    log, record = read_case_log(path), dict(read_metadata(path)[RUN_RECORD])
    record["summary_row"] = record["summary_row"].replace(
        '"status": "ok"', '"status": "ok", "rmse_z": 123.0', 1
    )
    write_case_log(
        path, to_trajectory(log), log.definition, log.versions, extra_metadata={RUN_RECORD: record}
    )
    result = run(study, "--out", out, "--resume")
    assert (
        "small-pid.mcap: not reused, its summary row differs" in result.output and "2 reused" in result.output
    )
    assert summary(out / "small").set_index("case_id").loc["small-pid", "rmse_z"] != 123.0


def start_run(study: Path, out: Path, *options: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "quadstudy", "run", str(study), "--out", str(out), *options],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


#: 130 cases: more than one batch of durable logs (results.commit: 64), so logs appear while the run
#: goes on even on a machine where it runs fast, and a signal sent after the first log lands mid-run.
MORE_THAN_A_BATCH = MANY.replace(
    "seed: [0,", "seed: [" + ", ".join(str(seed) for seed in range(20, 73)) + ", 0,"
)


def wait_for_logs(folder: Path, count: int, process: subprocess.Popen, seconds: float = 180) -> None:
    """Until ``count`` logs are written (the run is past its start-up, its workers are up); fails the
    test if the run ends or ``seconds`` pass first (on a loaded machine start-up takes long), so
    that a signal is never sent to a run that has not started its cases."""
    deadline = time.monotonic() + seconds
    while len(list(folder.glob("*.mcap"))) < count and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.01)
    assert len(list(folder.glob("*.mcap"))) >= count and process.poll() is None, (
        "the run wrote no log in time"
    )


def children(pid: int) -> list[int]:
    found = subprocess.run(
        ["pgrep", "-P", str(pid)], check=False, capture_output=True, text=True
    ).stdout.split()
    return [int(child) for child in found]


def gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not any(Path(f"/proc/{pid}").exists() and "zombie" not in _state(pid) for pid in pids):
            return True
        time.sleep(0.1)
    return False


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/status").read_text().split("State:")[1].split("\n")[0].lower()
    except (OSError, IndexError):
        return "zombie"


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc for the worker processes")
@pytest.mark.parametrize("sig, to_group, code", [(signal.SIGINT, True, 130), (signal.SIGTERM, False, 143)])
def test_an_interrupted_run_says_how_far_it_got_and_its_workers_go(tmp_path, sig, to_group, code):
    study, out = write(tmp_path, MORE_THAN_A_BATCH), tmp_path / "out"
    process = start_run(study, out, "--jobs", "2")
    wait_for_logs(out / "many", 1, process)
    workers = children(process.pid)
    (os.killpg if to_group else os.kill)(process.pid, sig)
    _, stderr = process.communicate(timeout=60)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert process.returncode == code and len(lines) == 1, stderr
    assert lines[0].startswith("interrupted: ") and lines[0].endswith(
        " of 130 cases written; rerun with --resume"
    )
    written = int(lines[0].split()[1])
    assert len(summary(out / "many")) == written == len(list((out / "many").glob("*.mcap")))
    assert gone_within(workers, 10)


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc for the worker processes")
def test_workers_exit_when_the_main_process_is_killed(tmp_path):
    study, out = write(tmp_path, MORE_THAN_A_BATCH), tmp_path / "out"
    process = start_run(study, out, "--jobs", "2")
    wait_for_logs(out / "many", 1, process)
    workers = children(process.pid)
    assert workers
    process.kill()
    process.communicate()
    assert gone_within(workers, 10)


def test_runs_killed_at_random_moments_leave_only_whole_logs_and_resume_to_the_same_summary(tmp_path):
    """kill -9 at a few random moments (seeded), each after a random delay of at most 2 s: every log
    left is whole (``check_log``) and --resume after the last kill completes to the uninterrupted summary."""
    study, out = write(tmp_path, MANY), tmp_path / "out"
    folder, rng = out / "many", random.Random(14)
    for _ in range(3):
        process = start_run(study, out, "--resume")
        time.sleep(rng.uniform(0.3, 2.0))
        process.kill()
        process.communicate()
        for log in folder.glob("*.mcap"):
            check_log(log)
    assert run(study, "--out", out, "--resume").exit_code == 0
    run(study, "--out", tmp_path / "whole")
    assert_same_summary(folder, tmp_path / "whole" / "many")
    assert_logs_complete(folder, summary(folder).case_id)


@pytest.mark.parametrize(
    "address, expected",
    [
        ("silent", "--scheduler: no Dask scheduler answers at 'tcp://127.0.0.1:{port}' within 0.5 s"),
        (
            "bogus://127.0.0.1:1",
            "--scheduler 'bogus://127.0.0.1:1': not a Dask address (unknown address scheme",
        ),
    ],
)
def test_a_scheduler_that_never_answers_or_a_bad_address_is_one_line(
    tmp_path, monkeypatch, address, expected
):
    pytest.importorskip("distributed")
    import socket

    from quadstudy.run import executors

    monkeypatch.setattr(executors, "CONNECT_TIMEOUT", 0.5)
    monkeypatch.setattr(executors, "HANDSHAKE_MARGIN", 0.5)
    with socket.socket() as listener:  # accepts connections, never says a word
        listener.bind(("127.0.0.1", 0))
        listener.listen(4)
        port = listener.getsockname()[1]
        if address == "silent":
            address = f"tcp://127.0.0.1:{port}"
        result = run(
            write(tmp_path, SMALL), "--out", tmp_path / "out", "--executor", "dask", "--scheduler", address
        )
    assert result.exit_code == 2 and one_line(result).startswith(expected.format(port=port)), result.output
    assert not (tmp_path / "out").exists()
