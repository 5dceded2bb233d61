"""Stability analysis: counts equal an independent recount from the raw MCAP messages and the run's
summary.csv; the verdict rules; a diverged case is reported, not crashed on."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from quadstudy.analysis import metrics
from quadstudy.analysis.stability import (
    read_results,
    stability_table,
    to_markdown,
    verdict,
    vstar_increase_steps,
    write_table,
)
from quadstudy.run.runner import failed_trajectory, run_study
from quadstudy.study.definition import load_study

STUDY = """
study: stability
base:
  duration: 12.0
  may_diverge: true
  divergence_limit: 20.0  # a runaway is declared diverged early (the default is 1e4)
  parameters: {mass: 2.0}
matrix:
  reference:
    - {kind: hover, position: [1.0, 1.0, 1.0], label: regulate}
    - {kind: chirp, label: chirp}
  controller:
    - {kind: mpc, terminal: dare, label: dare}
    - {kind: mpc, terminal: none, label: none}
  horizon: [3, 10]
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """8 MPC cases at m = 2 kg over 12 s; the none/N3 regulation case diverges after 10.8 s."""
    root = tmp_path_factory.mktemp("stability")
    (root / "stability.yaml").write_text(STUDY)
    run_study(load_study(root / "stability.yaml"), root / "results")
    return root / "results" / "stability"


def raw_solver(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """V* and stage cost straight from the /solver messages (null -> NaN), without quadstudy's reader."""
    with open(path, "rb") as stream:
        messages = [
            json.loads(m.data) for _, c, m in make_reader(stream).iter_messages() if c.topic == "/solver"
        ]
    column = lambda key: np.array([np.nan if m[key] is None else m[key] for m in messages], dtype=float)  # noqa: E731
    return column("cost"), column("stage_cost")


def recount(cost: np.ndarray, stage: np.ndarray) -> tuple[int, int]:
    """V* increases and Lyapunov violations, SPEC section 5, counted step by step."""
    scale = np.nanmax(np.abs(cost))
    increases = violations = 0
    for k in range(len(cost) - 1):
        if np.isfinite(cost[k]) and np.isfinite(cost[k + 1]):
            increases += cost[k + 1] > cost[k] + 1e-9 * scale + 1e-12
            lhs = cost[k + 1] - cost[k] + stage[k]
            violations += bool(np.isfinite(lhs) and lhs > 1e-6 * max(scale, 1.0))
    return increases, violations


def test_counts_equal_a_recount_from_the_raw_logs_and_the_summary(folder):
    records, problems = read_results(folder)
    rows = stability_table(records)
    assert not problems and len(rows) == 8
    with open(folder / "summary.csv", newline="") as stream:
        summary = {row["case_id"]: row for row in csv.DictReader(stream)}
    for row in rows:
        cost, stage = raw_solver(folder / f"{row['case_id']}.mcap")
        assert (row["vstar_increases"], row["lyapunov_violations"]) == recount(cost, stage), row["case_id"]
        for column in ("vstar_increases", "lyapunov_violations", "samples", "status"):
            assert str(row[column]) == summary[row["case_id"]][column]


def test_the_stability_study_shows_where_the_decrease_holds_and_where_it_is_lost(folder):
    rows = {row["case_id"]: row for row in stability_table(read_results(folder)[0])}
    # With the DARE terminal cost V* never increases; at m = 2 kg the first step saturates the
    # inputs, where the strict decrease (which assumes the terminal LQR feasible) may fail once.
    dare = rows["stability-dare-regulate-N10"]
    assert dare["vstar_increases"] == 0 and dare["lyapunov_violations"] <= 1
    assert dare["verdict"] in ("decrease holds", "V* non-increasing")
    assert rows["stability-dare-regulate-N10"]["fixed_point"]
    assert not rows["stability-dare-chirp-N10"]["fixed_point"]
    assert rows["stability-none-regulate-N10"]["verdict"] == "V* non-increasing"
    diverged = rows["stability-none-regulate-N3"]
    assert diverged["verdict"] == "diverged" and diverged["status"] == "diverged"
    assert diverged["last_logged_s"] == pytest.approx(0.2 * (diverged["samples"] - 1))
    assert diverged["fallback_steps"] > 0  # the QP turned infeasible on the way out


def test_increase_markers_use_the_summary_tolerance(folder):
    rng = np.random.default_rng(0)
    noisy = np.where(rng.random(60) < 0.2, np.nan, rng.normal(size=60).cumsum())
    logged = [record.trajectory.cost for record in read_results(folder)[0]]
    for cost in [noisy, *logged]:
        assert len(vstar_increase_steps(cost)) == metrics.value_function_stats(cost)["vstar_increases"]


def test_table_files(folder, tmp_path):
    rows = stability_table(read_results(folder)[0])
    csv_path, md_path = write_table(rows, tmp_path)
    with open(csv_path, newline="") as stream:
        assert [row["case_id"] for row in csv.DictReader(stream)] == [row["case_id"] for row in rows]
    text = md_path.read_text()
    assert text == to_markdown(rows) and "| stability-none-regulate-N3 |" in text and "**diverged**" in text


def synthetic(cost, stage, error, status="ok", moving=False):
    """A trajectory with the given V*, stage cost and x-position error (reference fixed unless moving)."""
    n = len(cost)
    reference = np.zeros((n, 4))
    if moving:
        reference[:, 1] = np.arange(n)
    state = np.zeros((n, 12))
    state[:, 0], state[:, 1] = error, reference[:, 1]
    base = failed_trajectory("")
    return replace(
        base,
        time=0.2 * np.arange(n),
        state=state,
        reference=reference,
        cost=np.asarray(cost, float),
        stage_cost=np.asarray(stage, float),
        status=status,
    )


def row_for(traj, fixed_point=True):
    row = {"status": traj.status, "fixed_point": fixed_point}
    row.update(metrics.value_function_stats(traj.cost))
    row.update(metrics.lyapunov_violations(traj.cost, traj.stage_cost, 1e-6 * np.nanmax(traj.cost)))
    return row


DECAY = np.array([8.0, 4.0, 2.0, 1.0, 0.5])
CASES = {
    "decrease holds": (DECAY, [3.0, 1.5, 0.8, 0.4, np.nan], [1.0, 0.5, 0.2, 0.1, 0.01]),
    "V* non-increasing": (DECAY, [5.0, 5.0, 5.0, 5.0, np.nan], [1.0, 0.5, 0.2, 0.1, 0.01]),
    "V* increases": ([8.0, 4.0, 5.0, 1.0, 0.5], [1.0] * 4 + [np.nan], [1.0, 0.5, 0.2, 0.1, 0.01]),
    "not converging": (DECAY, [1.0] * 4 + [np.nan], [1.0, 0.5, 0.9, 0.8, 0.9]),
    "growing": (DECAY, [1.0] * 4 + [np.nan], [0.5, 0.5, 0.6, 5.0, 50.0]),
}


@pytest.mark.parametrize("expected", CASES)
def test_verdict_rules(expected):
    cost, stage, error = CASES[expected]
    traj = synthetic(cost, stage, error)
    assert verdict(row_for(traj), traj) == expected


def test_verdict_diverged_wins_and_tracking_is_never_not_converging():
    cost, stage, error = CASES["decrease holds"]
    stopped = synthetic(cost, stage, error, status="diverged")
    assert verdict(row_for(stopped), stopped) == "diverged"
    tracking = synthetic(*CASES["not converging"], moving=True)
    assert verdict(row_for(tracking, fixed_point=False), tracking) == "V* non-increasing"


def test_logs_of_cases_not_in_the_last_run_are_left_out(folder, tmp_path):
    """A log whose case is not in summary.csv (a case removed from the study since) is not read as a
    result of the study, and the reader says why; without a summary every log is read."""
    import shutil

    copy = tmp_path / "stability"
    shutil.copytree(folder, copy)
    shutil.copy(copy / "stability-dare-regulate-N10.mcap", copy / "stability-removed-N7.mcap")
    records, problems = read_results(copy)
    assert "stability-removed-N7" not in [record.id for record in records]
    assert problems == ["stability-removed-N7.mcap: not a case of the last run (summary.csv), left out"]
    assert len(records) == len(read_results(folder)[0])
    (copy / "summary.csv").unlink()  # without it every log is read, but a log is only its own case's
    without_summary, problems = read_results(copy)
    assert len(without_summary) == len(records)
    assert problems == [
        "stability-removed-N7.mcap: records case id 'stability-dare-regulate-N10', not its file "
        "name; left out"
    ]
