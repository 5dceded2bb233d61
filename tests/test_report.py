"""quadstudy report on hand-made summaries: case selection, missing cases, formats, golden comparison."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from quadstudy.cli import app
from quadstudy.report import ReportError, build_report, golden, published, render
from quadstudy.report.render import csv_text, parse_csv
from quadstudy.report.tables import MISSING, disturbance_response
from quadstudy.results.trajectory import Trajectory

STEP_PID = {"rise_time_s": 0.36, "settling_time_s": 2.7, "overshoot_pct": 13.5}
STEP_MPC = {"rise_time_s": 0.48, "settling_time_s": 1.17, "overshoot_pct": 3.8}


def row(case_id: str, **changes) -> dict:
    """A summary row with the columns the report reads; metrics NaN unless given."""
    base = {
        "case_id": case_id,
        "study": "step_response",
        "profile": "paper",
        "controller": "pid",
        "horizon": None,
        "terminal": None,
        "reference": "step",
        "disturbance": "none",
        "plant": "linear",
        "mass": 20.0,
        "status": "ok",
        "message": "",
        "samples": 101,
        "max_abs_u": 1.0,
        **dict.fromkeys(
            (
                "rmse_x",
                "rmse_y",
                "rmse_z",
                "rmse_norm",
                "rise_time_s",
                "settling_time_s",
                "overshoot_pct",
                "vstar_max_increase",
                "lyapunov_worst",
            ),
            math.nan,
        ),
        **dict.fromkeys(
            (
                "n_inaccurate",
                "n_infeasible",
                "n_max_iter",
                "n_solver_error",
                "vstar_increases",
                "lyapunov_violations",
            ),
            0,
        ),
    }
    return {**base, **changes}


def mpc(case_id: str, **changes) -> dict:
    return row(case_id, **{"controller": "mpc", "horizon": 5, "terminal": "dare", **changes})


def write_summary(root, folder: str, rows: list[dict]):
    (root / folder).mkdir(parents=True, exist_ok=True)
    path = root / folder / "summary.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def tables_of(root, profile: str = "paper") -> dict:
    report = next(r for r in build_report(root) if r.profile == profile)
    return {table.key: table for table in report.tables}


@pytest.fixture
def step_results(tmp_path):
    write_summary(
        tmp_path,
        "step_response",
        [row("step_response-pid", **STEP_PID), mpc("step_response-mpc", **STEP_MPC)],
    )
    return tmp_path


def test_table2_puts_ours_beside_the_published_values(step_results):
    table = tables_of(step_results)["2"]
    for controller, ours in (("PID", STEP_PID), ("MPC", STEP_MPC)):
        for metric, value in ours.items():
            cell = table.cell(controller, metric)
            paper = published.TABLE2[controller][metric]
            assert (cell.value, cell.paper_value) == (value, paper)
            assert cell.rel_diff == pytest.approx((value - paper) / paper)
            assert (cell.study, cell.case_id, cell.status) == (
                "step_response",
                f"step_response-{controller.lower()}",
                "ok",
            )
    text = render(build_report(step_results), "markdown")
    assert (
        "| PID | 0.3600 / 0.3428 (+5.0 %) | 2.7000 / 2.7084 (-0.3 %) | 13.5000 / 14.5639 (-7.3 %) |" in text
    )


def test_no_published_value_becomes_a_result(tmp_path):
    """Cases present but every metric undefined: each value stays empty, the paper's stays beside it."""
    sweep = [
        mpc(f"horizon_sweep-N{n}", study="horizon_sweep", reference="path3d", horizon=n) for n in range(4, 11)
    ]
    write_summary(
        tmp_path,
        "paper",
        [
            row("step_response-pid"),
            mpc("step_response-mpc"),
            *sweep,
            row("chirp_tracking-pid", study="chirp_tracking", reference="chirp"),
            mpc("chirp_tracking-mpc", study="chirp_tracking", reference="chirp"),
        ],
    )
    tables = tables_of(tmp_path)
    cells = [cell for key in ("2", "3", "4") for cell in tables[key].cells]
    assert len(cells) == 6 + 3 + 28
    assert all(cell.value is None and cell.paper_value is not None and cell.status == "ok" for cell in cells)


def test_missing_cases_say_which_study_to_run(step_results, tmp_path):
    tables = tables_of(step_results)
    assert not tables["2"].missing
    assert "studies/chirp_tracking.yaml" in tables["3"].missing
    assert "studies/horizon_sweep.yaml" in tables["4"].missing
    assert "studies/disturbance.yaml" in tables["disturbance"].missing
    assert "studies/stability.yaml" in tables["stability"].missing
    assert "no readable MCAP case log" in tables["1"].missing
    text = render(build_report(step_results), "markdown")
    assert (
        "_Missing: no `horizon_sweep` cases in profile `paper`: run "
        f"`quadstudy run studies/horizon_sweep.yaml --out {step_results}`"
    ) in text  # where --results reads

    other = tmp_path / "match"
    write_summary(other, "paper_match", [row("step_response-pid", profile="paper_match")])
    mpc_cell = tables_of(other, "paper_match")["2"].cell("MPC", "rise_time_s")
    assert mpc_cell.status == MISSING and mpc_cell.value is None
    assert "studies/paper_match.yaml" in mpc_cell.note
    assert mpc_cell.paper_value == published.TABLE2["MPC"]["rise_time_s"]


def test_mpc_cell_uses_table1_horizon_and_says_when_ambiguous(tmp_path):
    write_summary(
        tmp_path,
        "step_response",
        [
            row("step_response-pid", **STEP_PID),
            mpc("step_response-N10", horizon=10, rise_time_s=9.0),
            mpc("step_response-stage", terminal="stage", rise_time_s=8.0),
            mpc("step_response-a", rise_time_s=0.5),
            mpc("step_response-b", rise_time_s=0.6),
        ],
    )
    cell = tables_of(tmp_path)["2"].cell("MPC", "rise_time_s")
    assert (cell.value, cell.case_id) == (0.5, "step_response-a")
    assert "2 cases match (step_response-a, step_response-b)" in cell.note


def test_cell_notes_diverged_cases_and_qp_fallbacks(tmp_path):
    write_summary(
        tmp_path,
        "step_response",
        [
            row("step_response-pid", **STEP_PID),
            mpc(
                "step_response-mpc",
                **STEP_MPC,
                status="diverged",
                message="diverged at t = 3 s",
                n_infeasible=4,
            ),
        ],
    )
    cell = tables_of(tmp_path)["2"].cell("MPC", "overshoot_pct")
    assert cell.status == "diverged"
    assert cell.note == "diverged at t = 3 s; 4 QP steps infeasible (the MPC's fallback input was applied)"


def test_a_case_in_two_folders_is_taken_from_the_newest_summary(tmp_path):
    old = write_summary(tmp_path, "paper", [row("step_response-pid", rise_time_s=1.0)])
    new = write_summary(tmp_path, "step_response", [row("step_response-pid", rise_time_s=2.0)])
    os.utime(old, ns=(1_000_000_000, 1_000_000_000))
    os.utime(new, ns=(2_000_000_000, 2_000_000_000))
    (report,) = build_report(tmp_path)
    assert report.case_count == 1
    assert next(t for t in report.tables if t.key == "2").cell("PID", "rise_time_s").value == 2.0
    assert report.notes == [
        f"step_response-pid: found in 2 folders ({old.parent}, {new.parent}); using {new.parent}"
    ]


def test_profiles_are_reported_separately_spec_profiles_first(tmp_path):
    write_summary(tmp_path, "a", [row("step_response-pid", profile="zzz", rise_time_s=3.0)])
    write_summary(tmp_path, "b", [row("step_response-pid", profile="paper_match", rise_time_s=2.0)])
    write_summary(tmp_path, "c", [row("step_response-pid", profile="paper", rise_time_s=1.0)])
    reports = build_report(tmp_path)
    assert [r.profile for r in reports] == ["paper", "paper_match", "zzz"]
    assert [next(t for t in r.tables if t.key == "2").cell("PID", "rise_time_s").value for r in reports] == [
        1,
        2,
        3,
    ]


def test_no_results_is_an_error_that_says_what_to_run(tmp_path):
    with pytest.raises(
        ReportError,
        match=r"holds no summary.csv nor \*/summary.csv; run `quadstudy run studies/paper.yaml` "
        "first",
    ):
        build_report(tmp_path)
    result = CliRunner().invoke(app, ["report", "--results", str(tmp_path / "nowhere")])
    assert result.exit_code == 2
    assert "does not exist; run `quadstudy run studies/paper.yaml`" in result.output
    result = CliRunner().invoke(app, ["report", "--results", str(tmp_path), "--format", "htm"])
    assert result.exit_code == 2 and "Invalid value for '--format'" in result.output


def test_html_is_refused_on_a_terminal_and_allowed_into_a_pipe(tmp_path, monkeypatch):
    write_summary(tmp_path, "step_response", [row("step_response-pid", **STEP_PID)])
    command = ["report", "--results", str(tmp_path), "--format", "html"]
    piped = CliRunner().invoke(app, command)  # CliRunner's standard output is no terminal
    assert piped.exit_code == 0 and "<html" in piped.stdout
    monkeypatch.setattr("quadstudy.cli._stdout_is_terminal", lambda: True)
    result = CliRunner().invoke(app, command)
    assert result.exit_code == 2 and result.output.strip().splitlines() == [
        "--format html: the page (megabytes, figures inline) is not for a terminal; give --out report.html"
    ]


def test_outside_a_checkout_the_hint_names_the_shipped_study(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["report", "--results", "nowhere"])
    assert result.exit_code == 2 and "does not exist; run `quadstudy run paper` first" in result.output
    write_summary(tmp_path / "results", "step_response", [row("step_response-pid", **STEP_PID)])
    missing = tables_of(Path("results"))["4"].missing
    assert "run `quadstudy run horizon_sweep` (or `paper`)" in missing


def test_csv_and_json_hold_one_record_per_cell_exactly(step_results):
    reports = build_report(step_results)
    records = [record for report in reports for record in report.records()]
    records += [record for report in reports for table in report.study_tables for record in table.records]
    assert parse_csv(render(reports, "csv")) == records
    assert json.loads(render(reports, "json")) == records
    assert list(records[0]) == [
        "table",
        "row",
        "column",
        "value",
        "paper_value",
        "rel_diff",
        "profile",
        "study",
        "case_id",
        "status",
        "note",
    ]
    rows = {(r["table"], r["row"], r["column"]) for r in records}
    assert {("2", "PID", "rise_time_s"), ("3", "reduction_pct", "rmse"), ("4", "Norm", "10")} <= rows


def test_cli_writes_the_requested_format_to_out(step_results, tmp_path):
    out = tmp_path / "report.tex"
    result = CliRunner().invoke(
        app, ["report", "--results", str(step_results), "--format", "latex", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert text.count(r"\toprule") == text.count(r"\bottomrule") == text.count(r"\midrule") >= 1
    assert r"Rise time (s) & Settling time (s) & Overshoot (\%)" in text
    assert r"PID & 0.3600 / 0.3428 (+5.0 \%)" in text
    assert r"z\_r = 1" in text


# --- disturbance metric ---------------------------------------------------------------------------


def test_disturbance_response_peak_and_interpolated_settling():
    t = np.arange(11.0)
    error = np.array([0, 0, 0, 0, 0, 1.0, 0.5, 0.1, 0.01, 0.0, 0.0])
    state = np.zeros((11, 12))
    state[:, 0] = 0.6 * error  # a 3-4-5 split of the error over x and z
    state[:, 2] = 1.0 + 0.8 * error
    reference = np.tile([0.0, 0.0, 1.0, 0.0], (11, 1))
    zeros = np.zeros(11)
    trajectory = Trajectory(
        time=t,
        state=state,
        reference=reference,
        input=np.zeros((11, 4)),
        disturbance=np.zeros((11, 3)),
        solver_status=["none"] * 11,
        solver_iterations=zeros.astype(int),
        solve_time_us=zeros,
        cost=zeros,
        qp_solved=zeros.astype(bool),
        active_constraints=zeros.astype(int),
        stage_cost=zeros,
    )
    response = disturbance_response(trajectory)
    assert response["peak_deviation_m"] == pytest.approx(1.0)
    assert response["peak_time_s"] == 5.0
    # the error leaves the 2 % band (0.02) for the last time between (7, 0.1) and (8, 0.01)
    assert response["settling_time_s"] == pytest.approx(7 + 0.08 / 0.09)
    assert response["final_deviation_m"] == pytest.approx(0.0, abs=1e-15)


# --- golden comparison ----------------------------------------------------------------------------


def records(**values) -> list[dict]:
    base = [
        {
            "table": "4",
            "row": "Norm",
            "column": "10",
            "value": 0.28,
            "paper_value": 0.626,
            "status": "ok",
            "study": "horizon_sweep",
            "case_id": "horizon_sweep-N10",
        },
        {
            "table": "stability",
            "row": "none hover N=3",
            "column": "lyapunov_worst",
            "value": 5e-11,
            "paper_value": None,
            "status": "ok",
            "study": "stability",
            "case_id": "stability-none-regulate-N3",
        },
        {
            "table": "stability",
            "row": "stage path3d N=3",
            "column": "samples",
            "value": 66,
            "paper_value": None,
            "status": "diverged",
            "study": "stability",
            "case_id": "stability-stage-path-N3",
        },
    ]
    for record in base:
        record.update(values.get(record["column"], {}))
    return base


def test_compare_accepts_the_stated_tolerances():
    assert golden.compare(records(), records(), "paper") == []
    assert golden.compare(records(**{"10": {"value": 0.28 * (1 + 9e-7)}}), records(), "paper") == []
    assert golden.compare(records(lyapunov_worst={"value": 3e-9}), records(), "paper") == []  # round-off
    assert golden.compare(records(samples={"value": 80}), records(), "paper") == []  # diverged: status only


def test_compare_allows_a_growing_v_star_its_spread_between_blas_kernels():
    """stage path3d N=4's worst V* growth: 116044.16 on the golden file's Intel machine, 116044.96 on
    AMD Zen (6.9e-6): the same code; 2e-4 is beyond what the kernels spread."""
    grown = {"value": 116044.15941623179}
    assert (
        golden.compare(
            records(lyapunov_worst={"value": 116044.96055750389}), records(lyapunov_worst=grown), "p"
        )
        == []
    )
    (line,) = golden.compare(
        records(lyapunov_worst={"value": 116044.15941623179 * (1 + 2e-4)}), records(lyapunov_worst=grown), "p"
    )
    assert "allowed rel 0.0001" in line


def test_compare_names_every_drifted_cell():
    drifted = records(
        **{"10": {"value": 0.28000056}}, lyapunov_worst={"value": 2e-6}, samples={"status": "ok"}
    )
    lines = golden.compare(drifted, records(), "paper_match")
    assert len(lines) == 3
    assert lines[0].startswith(
        "paper_match: table 4, row 'Norm', column '10': value 0.28000056 != golden 0.28 "
        "(relative 2.00e-06; allowed rel 1e-06"
    )
    assert lines[1].startswith(
        "paper_match: table stability, row 'none hover N=3', column 'lyapunov_worst': value"
    )
    assert (
        lines[2]
        == "paper_match: table stability, row 'stage path3d N=3', column 'samples': status 'ok' != golden 'diverged'"
    )
    assert golden.compare(records(**{"10": {"paper_value": 0.6}}), records(), "p") == [
        "p: table 4, row 'Norm', column '10': paper_value 0.6 != golden 0.626"
    ]


def test_compare_reports_cells_that_appear_or_disappear():
    lines = golden.compare(records()[1:], records()[:2], "paper")
    assert lines == [
        "paper: table 4, row 'Norm', column '10': cell no longer produced (golden value 0.28)",
        "paper: table stability, row 'stage path3d N=3', column 'samples': new cell not in the golden "
        "file (value 66)",
    ]


def test_golden_csv_round_trip_keeps_types():
    text = csv_text([{**records()[0], "rel_diff": None, "profile": "paper", "note": "a, b"}])
    (back,) = parse_csv(text)
    assert (
        back["value"] == 0.28 and back["rel_diff"] is None and back["note"] == "a, b" and back["table"] == "4"
    )
