"""End to end: `quadstudy run` on small studies; the logs read back recompute the summary."""

import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from quadstudy.analysis.summary import TIMING_COLUMNS, summarize
from quadstudy.cli import app
from quadstudy.results.mcaplog import read_case_log, to_trajectory
from quadstudy.study.case import CaseSpec

SMALL = """
    study: small
    base:
      duration: 4.0
      parameters: {mass: 2.0}
      reference: {kind: path3d}
    matrix:
      controller: [{kind: pid}, {kind: mpc, horizon: 4, label: mpc}]
      disturbance:
        - {label: calm}
        - label: gust
          forces: [{kind: pulse, start: 1.0, end: 2.0, direction: y, magnitude: 0.2, units: weight}]
"""


@pytest.fixture
def small_study(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text(textwrap.dedent(SMALL))
    return path


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def test_run_writes_logs_and_a_summary_that_the_logs_reproduce(small_study, tmp_path):
    out = tmp_path / "results"
    result = run("run", small_study, "--out", out)
    assert result.exit_code == 0, result.output
    summary = pd.read_csv(out / "small" / "summary.csv")
    assert list(summary.case_id) == ["small-pid-calm", "small-pid-gust", "small-mpc-calm", "small-mpc-gust"]
    assert set(summary.status) == {"ok"}
    for _, row in summary.iterrows():
        log = read_case_log(out / "small" / f"{row.case_id}.mcap")
        assert log.case_id == row.case_id and log.status == "ok"
        assert log.versions["quadstudy"] and log.versions["numpy"]
        recomputed = summarize(CaseSpec.model_validate(log.definition), to_trajectory(log))
        for column, value in recomputed.items():
            if column in TIMING_COLUMNS or column in (
                "message",
                "labels",
                "terminal",
                "cost",
                "backend",
                "horizon",
            ):
                continue
            logged = row[column]
            if isinstance(value, str):
                assert logged == value, column
            else:
                np.testing.assert_allclose(
                    float(logged), float(value), rtol=1e-12, atol=1e-12, err_msg=column
                )
        assert len(log.topics["/state"]["z"]) == 21


def test_backend_option_switches_every_mpc_case(small_study, tmp_path):
    result = run("run", small_study, "--out", tmp_path, "--backend", "cvxpy")
    assert result.exit_code == 0, result.output
    summary = pd.read_csv(tmp_path / "small" / "summary.csv")
    assert set(summary.backend.dropna()) == {"cvxpy"}
    log = read_case_log(tmp_path / "small" / "small-mpc-gust.mcap")
    assert log.definition["controller"]["backend"] == "cvxpy"


def test_unknown_backend_option_is_bad_input(small_study, tmp_path):
    result = run("run", small_study, "--out", tmp_path, "--backend", "gurobi")
    assert result.exit_code == 2 and "unknown backend 'gurobi'" in result.output
    assert not (tmp_path / "small").exists()


def test_malformed_study_exits_2_with_one_line_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("study: bad\nbase: {controller: {kind: mpc, horizon: 0}}\n")
    out = tmp_path / "out"
    process = subprocess.run(
        [sys.executable, "-m", "quadstudy", "run", str(bad), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert process.returncode == 2
    assert process.stderr.strip().splitlines() == [
        f"{bad}: base.controller.horizon: must be greater than 0 (got 0)"
    ]
    assert "Traceback" not in process.stderr + process.stdout
    assert not out.exists()


def test_failing_and_diverging_cases_are_recorded_and_the_study_goes_on(tmp_path):
    study = tmp_path / "rough.yaml"
    study.write_text(
        textwrap.dedent("""
        study: rough
        base:
          duration: 3.0
          reference: {kind: hover, position: [0, 0, 1]}
          initial_state: {theta: 0.05, q: 2.0}
          divergence_limit: 10.0
          may_diverge: false
        matrix:
          controller:
            - {kind: mpc, label: good}
            - {kind: mpc, label: boxed, angle_bounds: [0.01, 0.01, 0.01], input_bound: 0.01}
            - {kind: pid, label: runaway, kp: 0.0, kd: 0.0}
          parameters:
            - {label: tiny, inertia: 1.0e-300}
            - {label: normal, mass: 2.0}
        """)
    )
    # inertia 1e-300 overflows the model (the case raises); a PID with no gain on a pitched, spinning
    # vehicle runs away (diverges); the boxed MPC has no feasible QP (falls back, then runs away too).
    result = run("run", study, "--out", tmp_path)
    summary = pd.read_csv(tmp_path / "rough" / "summary.csv").set_index("case_id")
    assert result.exit_code == 1, result.output
    assert summary.loc["rough-good-normal", "status"] == "ok"
    assert summary.loc["rough-good-tiny", "status"] == "failed"
    assert summary.loc["rough-boxed-normal", "status"] == "diverged"  # infeasible QPs, then too little thrust
    assert summary.loc["rough-boxed-normal", "n_optimal"] < summary.loc["rough-boxed-normal", "samples"]
    assert summary.loc["rough-runaway-normal", "status"] == "diverged"
    assert "divergence_limit" in summary.loc["rough-runaway-normal", "message"]
    assert len(summary) == 6
    log = read_case_log(tmp_path / "rough" / "rough-good-tiny.mcap")
    assert log.status == "failed" and log.message


def test_validate_checks_without_running(small_study, tmp_path):
    result = run("validate", small_study)
    assert result.exit_code == 0 and "4 cases" in result.output


def test_validate_notes_the_plain_condensing_at_long_horizons(tmp_path):
    study = tmp_path / "plain.yaml"
    study.write_text(
        textwrap.dedent("""
        study: plain
        base: {duration: 1.0}
        matrix:
          controller:
            - {kind: mpc, horizon: 20, condensing: plain}
            - {kind: mpc, horizon: 30, condensing: plain}
            - {kind: mpc, horizon: 40}
    """)
    )
    result = run("validate", study)
    assert result.exit_code == 0, result.output
    notes = [line for line in result.output.splitlines() if line.startswith("note:")]
    assert (
        len(notes) == 1 and "1 case(s)" in notes[0] and "N = 30:" in notes[0] and "prestabilized" in notes[0]
    )


def test_progress_on_a_terminal_counts_simulated_steps(small_study, tmp_path, monkeypatch):
    """On a terminal the bar advances by each finished case's steps and ends at the study's total."""
    import io

    import typer

    from quadstudy import cli
    from quadstudy.run.runner import RunOptions
    from quadstudy.study.definition import load_study

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    updates, real_bar = [], typer.progressbar

    def recording_bar(*args, **kwargs):
        bar = real_bar(*args, **kwargs)
        real_update = bar.update
        bar.update = lambda steps: (updates.append(steps), real_update(steps))[1]
        return bar

    monkeypatch.setattr("sys.stderr", Terminal())
    monkeypatch.setattr(typer, "progressbar", recording_bar)
    study = load_study(small_study)
    outcomes = cli._run_with_progress(study, tmp_path / "out", RunOptions())
    assert len(outcomes) == 4 and sum(updates) == study.steps
    assert sorted(updates) == sorted(case.samples for case in study.cases)


def test_a_ctrl_c_while_the_cli_loads_ends_the_command_in_one_line():
    """The first half second of the command is Python importing the CLI (typer, numpy, pydantic): a
    Ctrl-C there ends it as one during a run does, "interrupted" and exit 130, without a traceback."""
    script = textwrap.dedent(
        """
        import sys

        class Interrupting:  # a Ctrl-C at the moment the CLI module is imported
            def find_spec(self, name, path=None, target=None):
                if name == "quadstudy.cli":
                    raise KeyboardInterrupt

        sys.meta_path.insert(0, Interrupting())
        sys.argv = ["quadstudy", "run", "paper"]
        from quadstudy.entry import main

        main()
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stderr, done.stdout) == (130, "interrupted\n", "")
