"""quadstudy report on a study of one's own: its case table, pivots over seeds, comparisons, formats."""

from __future__ import annotations

import json
import math
import re

import pandas as pd
import pytest
from typer.testing import CliRunner

from quadstudy.cli import app
from quadstudy.report import ReportError, TableRequest, build_report, render, study_table
from quadstudy.report.render import parse_csv
from quadstudy.report.study_tables import compare_cells, pivot_cells

METRICS = dict.fromkeys(
    (
        "rmse_x",
        "rmse_y",
        "rmse_z",
        "rmse_psi",
        "rise_time_s",
        "settling_time_s",
        "overshoot_pct",
        "solve_time_p50_us",
        "solve_time_p99_us",
    ),
    math.nan,
)


def case(
    controller: str, seed: int, mass: float, rmse: float, horizon: int | None = 5, status: str = "ok"
) -> dict:
    """A summary row of study ``mine`` (axes: controller, horizon, parameters, seed)."""
    labels = [f"controller={controller}"] + ([f"horizon=N{horizon}"] if controller == "mpc" else [])
    labels += [f"parameters=m{mass:g}", f"seed=s{seed}"]
    parts = [controller] + ([f"N{horizon}"] if controller == "mpc" else []) + [f"m{mass:g}", f"s{seed}"]
    return {
        "case_id": "-".join(["mine", *parts]),
        "study": "mine",
        "profile": "mine",
        "controller": controller,
        "horizon": horizon if controller == "mpc" else None,
        "terminal": "dare" if controller == "mpc" else None,
        "reference": "figure8",
        "disturbance": "none",
        "plant": "linear",
        "mass": mass,
        "model_mass": mass,
        "seed": seed,
        "labels": ";".join(labels),
        "status": status,
        "message": "",
        "samples": 11,
        **METRICS,
        "rmse_norm": rmse,
        "max_abs_u": 2.0 * rmse,
        "qp_steps": 10,
        "fallback_steps": 0,
        "vstar_increases": 1,
    }


#: rmse_norm by (controller, horizon, mass) over seeds 1-3; the MPC N10 m20 seed-3 case diverged.
RMSE = {
    ("pid", None, 2.0): (0.5, 0.5, 0.5),
    ("mpc", 5, 2.0): (0.1, 0.2, 0.3),
    ("mpc", 10, 2.0): (0.1, 0.1, 0.4),
    ("pid", None, 20.0): (0.6, 0.6, 0.6),
    ("mpc", 5, 20.0): (0.2, 0.2, 0.2),
    ("mpc", 10, 20.0): (0.3, 0.5, 9.0),
}


@pytest.fixture
def summary() -> pd.DataFrame:
    rows = [
        case(
            controller,
            seed,
            mass,
            value,
            horizon,
            "diverged" if (horizon, mass, seed) == (10, 20.0, 3) else "ok",
        )
        for (controller, horizon, mass), values in RMSE.items()
        for seed, value in enumerate(values, 1)
    ]
    return pd.DataFrame(rows)


@pytest.fixture
def results(tmp_path, summary) -> tuple:
    folder = tmp_path / "mine"
    folder.mkdir()
    summary.to_csv(folder / "summary.csv", index=False)
    return tmp_path, folder


def test_case_table_has_one_row_per_case_with_its_axes_and_the_metrics_that_apply(summary):
    table = study_table(summary)
    assert list(table.index) == list(summary["case_id"])
    assert list(table.columns[:5]) == ["controller", "horizon", "parameters", "seed", "mass"]
    assert {"status", "rmse_norm", "max_abs_u", "qp_steps", "vstar_increases"} <= set(table.columns)
    assert "rise_time_s" not in table.columns  # no step reference: undefined for every case, left out
    assert "terminal" not in table.columns  # dare for every MPC, n/a for the PIDs: tells no case apart
    assert table.loc["mine-mpc-N5-m2-s3", "horizon"] == 5 and table.loc["mine-pid-m2-s1", "horizon"] == "—"


def test_pivot_aggregates_seeds_and_counts_unfinished_cases_apart(summary):
    cells = pivot_cells(summary, "horizon", "mass", "rmse_norm")
    cell = cells[(cells["horizon"] == 5) & (cells["mass"] == 2)].iloc[0]
    assert (cell["mean"], cell["min"], cell["max"], cell["count"]) == (pytest.approx(0.2), 0.1, 0.3, 3)
    assert cell["std"] == pytest.approx(0.1)  # sample std (n - 1)
    diverged = cells[(cells["horizon"] == 10) & (cells["mass"] == 20)].iloc[0]
    assert diverged["mean"] == pytest.approx(0.4) and diverged["max"] == 0.5  # the diverged 9.0 is not in it
    assert (diverged["count"], diverged["diverged"], diverged["failed"], diverged["lost"]) == (2, 1, 0, 0)
    grid = study_table(summary, pivot="horizon,mass", metric="rmse_norm", stat="max")
    assert list(grid.index) == ["—", 5, 10] and list(grid.columns) == [2, 20]
    assert grid.loc[10, 20] == 0.5 and grid.loc["—", 2] == 0.5


def test_pivot_splits_rows_by_any_other_axis_that_varies_in_a_cell(summary):
    lost = summary.assign(status=summary["status"].where(summary["case_id"] != "mine-pid-m2-s1", "lost"))
    cells = pivot_cells(lost, "seed", "mass", "rmse_norm")
    assert list(cells.columns[:3]) == ["seed", "controller", "horizon"]  # never averaged over controllers
    assert len(cells) == 3 * 3 * 2 and (cells["count"] + cells["diverged"] + cells["lost"] == 1).all()
    assert (
        cells.loc[(cells["seed"] == 1) & (cells["controller"] == "pid") & (cells["mass"] == 2), "lost"].item()
        == 1
    )


def test_compare_gives_the_relative_difference_with_every_other_axis_equal(summary):
    cells = compare_cells(summary, "controller", "pid", "mpc")
    pair = cells[
        (cells["horizon"] == 5)
        & (cells["mass"] == 2)
        & (cells["seed"] == 2)
        & (cells["metric"] == "rmse_norm")
    ].iloc[0]  # the PID (no horizon) pairs with every MPC
    assert (pair["a_case"], pair["b_case"]) == ("mine-pid-m2-s2", "mine-mpc-N5-m2-s2")
    assert pair["rel_diff"] == pytest.approx((0.2 - 0.5) / 0.5)
    assert len(cells[cells["metric"] == "rmse_norm"]) == 12
    diverged = cells[(cells["b_case"] == "mine-mpc-N10-m20-s3") & (cells["metric"] == "rmse_norm")].iloc[0]
    assert math.isnan(diverged["rel_diff"]) and diverged["b_status"] == "diverged"
    grid = study_table(summary, compare="controller=pid,mpc")
    assert grid.loc[("m2", 2, 2, 2, 5), "rmse_norm"] == pytest.approx(-0.6) and grid.shape == (12, 5)
    by_mass = compare_cells(summary, "mass", "2", "20")  # a case column, matched as a number
    assert set(by_mass["a_case"].str.contains("-m2-")) == {True} and "parameters" not in by_mass


@pytest.mark.parametrize(
    ("request_", "message"),
    [
        (
            TableRequest(pivot="horizon,weight", metric="rmse_norm"),
            "--pivot: 'weight' is not an axis of study mine; "
            "its axes: controller, horizon, parameters, seed, mass",
        ),
        (TableRequest(pivot="horizon,mass"), "--metric: needed with --pivot"),
        (
            TableRequest(pivot="horizon,mass", metric="rmse_w"),
            "--metric: 'rmse_w' is not a metric of study mine",
        ),
        (TableRequest(pivot="horizon", metric="rmse_norm"), "--pivot: expected ROWS,COLUMNS"),
        (TableRequest(compare="controller=pid"), "--compare: expected AXIS=A,B"),
        (TableRequest(compare="controller=pid,lqr"), "--compare: no case of study mine has controller = lqr"),
    ],
)
def test_a_bad_request_is_one_line_naming_the_option(results, request_, message):
    root, _ = results
    with pytest.raises(ReportError) as error:
        build_report(root, request_)
    assert len(error.value.lines) == 1 and error.value.lines[0].startswith(message)


def test_a_misspelt_metric_is_said_once_for_every_study_with_the_closest_names(results, summary):
    root, _ = results
    (root / "theirs").mkdir()
    theirs = summary.assign(study="theirs", case_id=summary["case_id"].str.replace("mine", "theirs"))
    theirs.to_csv(root / "theirs" / "summary.csv", index=False)
    result = CliRunner().invoke(
        app, ["report", "--results", str(root), "--pivot", "horizon,mass", "--metric", "rmse_nrm"]
    )
    lines = [line for line in result.output.splitlines() if "rmse_nrm" in line]
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert lines[0].startswith(
        "--metric: 'rmse_nrm' is not a metric of study mine, theirs; did you mean 'rmse_norm'"
    ), lines


def test_cli_pivot_and_compare_in_every_format_from_one_study_folder(results):
    _, folder = results
    base = ["report", "--results", str(folder)]
    outputs = {}
    for fmt in ("markdown", "csv", "latex", "json"):
        for option in (
            ["--pivot", "horizon,mass", "--metric", "rmse_norm"],
            ["--compare", "controller=pid,mpc"],
        ):
            result = CliRunner().invoke(app, [*base, *option, "--format", fmt])
            assert result.exit_code == 0, result.output
            outputs[fmt, option[0]] = result.output
    assert re.search(r"\| 10 +\| +0.2000 \| 0.4000 \(n = 2, 1 diverged\) \|", outputs["markdown", "--pivot"])
    assert "Missing" not in outputs["markdown", "--pivot"] and "Table 1" not in outputs["markdown", "--pivot"]
    records = parse_csv(outputs["csv", "--pivot"])
    assert len(records) == 6 and {r["table"] for r in records} == {"pivot"}  # one record per cell
    assert (
        json.loads(outputs["json", "--pivot"])[0]["cases"] == "mine-pid-m2-s1;mine-pid-m2-s2;mine-pid-m2-s3"
    )
    assert len(json.loads(outputs["json", "--compare"])) == len(parse_csv(outputs["csv", "--compare"]))
    assert "-60.0 %" in outputs["markdown", "--compare"]  # (0.2 - 0.5) / 0.5
    for fmt_option in (("latex", "--pivot"), ("latex", "--compare")):
        assert_valid_latex(outputs[fmt_option])


def test_compare_reads_an_arrow_in_latex_and_no_negative_zero(tmp_path, summary):
    nearly = summary["case_id"] == "mine-mpc-N5-m20-s1"
    summary.loc[nearly, ["rmse_norm", "max_abs_u"]] = [
        0.6 * (1 - 1e-5),
        1.2 * (1 - 1e-5),
    ]  # PID m20: 0.6, 1.2
    summary.to_csv(tmp_path / "summary.csv", index=False)
    base = ["report", "--results", str(tmp_path), "--compare", "controller=pid,mpc", "--format"]
    latex_text = CliRunner().invoke(app, [*base, "latex"]).output
    assert (
        r"controller = pid $\rightarrow$ controller = mpc" in latex_text and "textgreater" not in latex_text
    )
    markdown_text = CliRunner().invoke(app, [*base, "markdown"]).output
    assert "+0.0 %" in markdown_text and "-0.0 %" not in markdown_text


def assert_valid_latex(text: str) -> None:
    """Balanced environments and braces, every _ % & escaped outside math, exponents in math mode."""
    assert text.count(r"\begin{table}") == text.count(r"\end{table}") >= 1
    assert text.count(r"\begin{tabular}") == text.count(r"\end{tabular}") == text.count(r"\toprule")
    assert not re.search(r"\\caption\{Table \d+:", text)  # LaTeX numbers captions itself
    body = "\n".join(line for line in text.splitlines() if not line.startswith("%"))
    outside_math = re.sub(r"\$[^$]*\$", "", body)
    assert not re.search(r"(?<!\\)[_%&#](?![^\n]*\\\\$)", outside_math.replace(" & ", " ")), outside_math
    assert not re.search(r"\d\.?\d*e[+-]?\d", outside_math)
    assert body.count("{") == body.count("}")


def test_latex_of_the_paper_tables_has_no_doubled_table_number_and_math_exponents(tmp_path):
    from tests.test_report import row, write_summary

    write_summary(tmp_path, "step_response", [row("step_response-pid", rise_time_s=3.2e-5)])
    text = render(build_report(tmp_path), "latex")
    assert r"\caption{altitude step z\_r = 1, PID vs MPC (profile paper)}" in text
    assert r"PID & $3.200 \times 10^{-5}$ / 0.3428 (-100.0 \%)" in text
    assert_valid_latex(text)


def test_a_study_of_ones_own_gets_its_table_and_no_paper_tables(results):
    root, _ = results
    (report,) = build_report(root)
    assert report.tables == [] and [t.title for t in report.study_tables] == ["Study `mine`: every case"]
    text = render([report], "markdown")
    assert "Missing" not in text and "### Study `mine`: every case" in text
    records = parse_csv(render([report], "csv"))
    assert len(records) == 18 * study_table(pd.read_csv(root / "mine" / "summary.csv")).shape[1]


def test_the_command_line_offers_exactly_the_reports_formats_and_statistics():
    from typing import get_args

    from quadstudy import cli
    from quadstudy.report import FORMATS
    from quadstudy.report.study_tables import STATS

    assert get_args(cli.ReportFormat) == FORMATS and get_args(cli.Stat) == STATS
    result = CliRunner().invoke(app, ["report", "--help"], env={"COLUMNS": "200"})
    assert "markdown|csv|latex|json|html" in result.output and "mean|std|min|max|count" in result.output
